//! ParaView files: VTK XML poly data (`.vtp`: points and lines) and image data
//! (`.vti`: the fluid), binary in an appended raw block (`header_type="UInt64"`), and
//! `.pvd` collections over time (docs/paraview.md). Every file is written to a
//! temporary sibling and renamed into place, so a reader never sees part of one.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::RunError;

use super::{io_err, write_atomic};

/// The values of one data array.
pub enum Values<'a> {
    /// 64-bit reals.
    F64(&'a [f64]),
    /// 32-bit reals (the fluid fields: a picture, not the record).
    F32(&'a [f32]),
    /// 64-bit signed integers (ids).
    I64(&'a [i64]),
    /// 32-bit signed integers (counts, labels).
    I32(&'a [i32]),
    /// Bytes (flags).
    U8(&'a [u8]),
}

impl Values<'_> {
    fn type_name(&self) -> &'static str {
        match self {
            Values::F64(_) => "Float64",
            Values::F32(_) => "Float32",
            Values::I64(_) => "Int64",
            Values::I32(_) => "Int32",
            Values::U8(_) => "UInt8",
        }
    }
    fn bytes(&self) -> Vec<u8> {
        match self {
            Values::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::I64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::I32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::U8(v) => v.to_vec(),
        }
    }
}

/// A named data array with `components` values per point or cell.
pub struct Array<'a> {
    /// Its name in ParaView.
    pub name: &'a str,
    /// Values per tuple (1 or 3).
    pub components: usize,
    /// The values.
    pub values: Values<'a>,
}

impl<'a> Array<'a> {
    /// A scalar array.
    pub fn scalar(name: &'a str, values: Values<'a>) -> Self {
        Self {
            name,
            components: 1,
            values,
        }
    }
    /// A 3-vector array.
    pub fn vector(name: &'a str, values: &'a [f64]) -> Self {
        Self {
            name,
            components: 3,
            values: Values::F64(values),
        }
    }
}

/// The XML text and the appended block, built array by array.
struct Appended {
    xml: String,
    data: Vec<u8>,
}

impl Appended {
    fn new(kind: &str, extra: &str) -> Self {
        let mut xml = String::from("<?xml version=\"1.0\"?>\n");
        let _ = writeln!(
            xml,
            "<VTKFile type=\"{kind}\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
        );
        let _ = writeln!(xml, "  <{kind}{extra}>");
        Self {
            xml,
            data: Vec::new(),
        }
    }
    fn array(&mut self, a: &Array<'_>) {
        let bytes = a.values.bytes();
        let _ = writeln!(
            self.xml,
            "        <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{}\"/>",
            a.values.type_name(),
            a.name,
            a.components,
            self.data.len()
        );
        self.data
            .extend_from_slice(&(bytes.len() as u64).to_le_bytes());
        self.data.extend_from_slice(&bytes);
    }
    fn line(&mut self, s: &str) {
        self.xml.push_str(s);
        self.xml.push('\n');
    }
    fn finish(mut self, kind: &str) -> Vec<u8> {
        let _ = writeln!(self.xml, "  </{kind}>");
        self.xml.push_str("  <AppendedData encoding=\"raw\">\n   _");
        let mut out = self.xml.into_bytes();
        out.extend_from_slice(&self.data);
        out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
        out
    }
}

/// Writes poly data: `points` (3 per point), each point a vertex when `lines` is
/// `None`, else the lines `lines` (pairs of point indices); `point_data` per point,
/// `cell_data` per vertex or line.
pub fn write_poly_data(
    path: &Path,
    points: &[f64],
    lines: Option<&[[u32; 2]]>,
    point_data: &[Array<'_>],
    cell_data: &[Array<'_>],
) -> Result<(), RunError> {
    let n = points.len() / 3;
    let (nv, nl) = match lines {
        Some(l) => (0, l.len()),
        None => (n, 0),
    };
    let mut f = Appended::new("PolyData", "");
    f.line(&format!(
        "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{nv}\" NumberOfLines=\"{nl}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
    ));
    f.line("      <PointData>");
    for a in point_data {
        f.array(a);
    }
    f.line("      </PointData>");
    f.line("      <CellData>");
    for a in cell_data {
        f.array(a);
    }
    f.line("      </CellData>");
    f.line("      <Points>");
    f.array(&Array::vector("Points", points));
    f.line("      </Points>");
    let (conn, offsets): (Vec<i64>, Vec<i64>) = match lines {
        Some(l) => (
            l.iter().flat_map(|p| [p[0] as i64, p[1] as i64]).collect(),
            (1..=l.len() as i64).map(|k| 2 * k).collect(),
        ),
        None => ((0..n as i64).collect(), (1..=n as i64).collect()),
    };
    for section in ["Verts", "Lines"] {
        let used = (section == "Lines") == lines.is_some();
        f.line(&format!("      <{section}>"));
        let (c, o): (&[i64], &[i64]) = if used { (&conn, &offsets) } else { (&[], &[]) };
        f.array(&Array::scalar("connectivity", Values::I64(c)));
        f.array(&Array::scalar("offsets", Values::I64(o)));
        f.line(&format!("      </{section}>"));
    }
    f.line("    </Piece>");
    write_atomic(path, &f.finish("PolyData"))
}

/// Writes image data of `dims` points (x fastest in every array), the first at
/// `origin`, `spacing` apart (m).
pub fn write_image_data(
    path: &Path,
    dims: [usize; 3],
    origin: [f64; 3],
    spacing: f64,
    point_data: &[Array<'_>],
) -> Result<(), RunError> {
    let [nx, ny, nz] = dims;
    let extent = format!("0 {} 0 {} 0 {}", nx - 1, ny - 1, nz - 1);
    let mut f = Appended::new(
        "ImageData",
        &format!(
            " WholeExtent=\"{extent}\" Origin=\"{:e} {:e} {:e}\" Spacing=\"{spacing:e} {spacing:e} {spacing:e}\"",
            origin[0], origin[1], origin[2]
        ),
    );
    f.line(&format!("    <Piece Extent=\"{extent}\">"));
    f.line("      <PointData>");
    for a in point_data {
        f.array(a);
    }
    f.line("      </PointData>");
    f.line("      <CellData>");
    f.line("      </CellData>");
    f.line("    </Piece>");
    write_atomic(path, &f.finish("ImageData"))
}

/// Writes a `.pvd` collection of `(time, file)` frames (file names relative to it).
pub fn write_collection(path: &Path, frames: &[(f64, String)]) -> Result<(), RunError> {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, file) in frames {
        let _ = writeln!(
            s,
            "    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{file}\"/>"
        );
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    write_atomic(path, s.as_bytes())
}

/// Creates a directory (and its parents) for ParaView files.
pub fn ensure_dir(dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poly_data_offsets_count_the_header_and_bytes() {
        let dir = std::env::temp_dir().join(format!("lbdem-vtk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.vtp");
        let pts = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        write_poly_data(
            &path,
            &pts,
            Some(&[[0, 1]]),
            &[Array::scalar("r", Values::F64(&[0.5, 0.5]))],
            &[Array::scalar("f", Values::F64(&[2.0]))],
        )
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("NumberOfPoints=\"2\""));
        assert!(text.contains("NumberOfLines=\"1\""));
        // r: 8 + 16 bytes, then f at 24.
        assert!(
            text.contains("Name=\"f\" NumberOfComponents=\"1\" format=\"appended\" offset=\"24\"")
        );
        let block = text.find("encoding=\"raw\">").unwrap();
        let start = block + bytes[block..].iter().position(|&b| b == b'_').unwrap() + 1;
        let data = &bytes[start..];
        assert_eq!(u64::from_le_bytes(data[..8].try_into().unwrap()), 16);
        assert_eq!(f64::from_le_bytes(data[8..16].try_into().unwrap()), 0.5);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
