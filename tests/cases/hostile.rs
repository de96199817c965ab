//! Hostile case files: every example of every kind, mutated at random (values made
//! zero, negative, NaN, infinite, huge, of the wrong type; lines deleted, duplicated,
//! swapped or cut; keys misspelt; garbage inserted), parsed and validated. Never a
//! panic; every refusal names a key or, for text that is not TOML, its line.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use lbdem::{Case, CaseError};

/// Every case file shipped, of every kind, and the tiny sand-production case.
fn corpus() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut out = Vec::new();
    for dir in [root.clone(), root.join("validation"), root.join("paper")] {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                out.push((
                    p.display().to_string(),
                    std::fs::read_to_string(&p).unwrap(),
                ));
            }
        }
    }
    out.push((
        "tiny sand".into(),
        crate::cases::sand_production::TINY.into(),
    ));
    out.sort();
    out
}

const VALUES: &[&str] = &[
    "0",
    "-1",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "1e300",
    "1e-300",
    "1e20",
    "4294967296",
    "18446744073709551615",
    "\"x\"",
    "true",
    "[]",
    "{}",
    "[1, 2]",
    "0.5",
    "1",
    "\"rigid\"",
];

/// One random edit of `text`.
fn mutate(text: &str, rng: &mut testkit::Lcg) -> String {
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return "x = 1\n".into();
    }
    let pick = |rng: &mut testkit::Lcg, n: usize| {
        ((rng.uniform() * n as f64) as usize).min(n.saturating_sub(1))
    };
    let k = pick(rng, lines.len());
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    match pick(rng, 7) {
        // A value replaced.
        0 | 1 => {
            let assignments: Vec<usize> = (0..lines.len())
                .filter(|&i| lines[i].contains(" = ") && !lines[i].trim_start().starts_with('#'))
                .collect();
            if !assignments.is_empty() {
                let i = assignments[pick(rng, assignments.len())];
                let key = lines[i].split(" = ").next().unwrap();
                out[i] = format!("{key} = {}", VALUES[pick(rng, VALUES.len())]);
            }
        }
        // A line deleted.
        2 => {
            out.remove(k);
        }
        // A line duplicated.
        3 => out.insert(k, lines[k].to_string()),
        // A key misspelt.
        4 => out[k] = lines[k].replacen(" = ", "x = ", 1),
        // Two lines swapped.
        5 => {
            let j = pick(rng, lines.len());
            out.swap(k, j);
        }
        // Cut, or garbage.
        _ => {
            if rng.uniform() < 0.5 {
                let cut = pick(rng, text.len());
                let mut c = cut;
                while !text.is_char_boundary(c) {
                    c -= 1;
                }
                return text[..c].to_string();
            }
            out.insert(
                k,
                ["[[[", "= 1", "a.b.c = {", "\u{0}\u{1}", "[run]"][pick(rng, 5)].into(),
            );
        }
    }
    out.join("\n") + "\n"
}

#[test]
fn mutated_cases_of_every_kind_are_refused_naming_the_key_never_panicking() {
    let mut rng = testkit::Lcg::new(testkit::env_or("LBDEM_FUZZ_SEED", 2026u64));
    let files = corpus();
    assert!(files.len() >= 15, "{}", files.len());
    let per_file = testkit::env_or("LBDEM_FUZZ_CASES", 400usize);
    let (mut refused, mut accepted) = (0usize, 0usize);
    for (name, text) in &files {
        for n in 0..per_file {
            // Up to three edits on one text.
            let mut t = text.clone();
            for _ in 0..1 + (n % 3) {
                t = mutate(&t, &mut rng);
            }
            if let Ok(f) = std::env::var("LBDEM_FUZZ_LAST") {
                std::fs::write(f, format!("# {name}\n{t}")).unwrap();
            }
            let started = std::time::Instant::now();
            let parsed = catch_unwind(AssertUnwindSafe(|| {
                Case::parse(&t, Some(Path::new(name))).map(|c| {
                    // What `lbdem check` prints must not panic either.
                    let _ = c.derived();
                    c.kind()
                })
            }));
            let took = started.elapsed().as_secs_f64();
            if took > 0.5 {
                eprintln!("{name}: {took:.2} s to parse and check:\n{t}");
            }
            match parsed {
                Err(_) => panic!("{name}: panicked on\n{t}"),
                Ok(Ok(_)) => accepted += 1,
                Ok(Err(e)) => {
                    refused += 1;
                    let msg = e.to_string();
                    let names_it = match &e {
                        CaseError::Invalid { key, .. } => !key.is_empty(),
                        CaseError::Syntax { key, message, .. } => {
                            key.is_some() || message.contains("line")
                        }
                        CaseError::Io { .. } => msg.contains("structure") || msg.contains("file"),
                    };
                    assert!(
                        names_it,
                        "{name}: the error names no key:\n{msg}\n--- case:\n{t}"
                    );
                }
            }
        }
    }
    eprintln!(
        "{} files × {per_file}: {refused} refused, {accepted} accepted",
        files.len()
    );
    assert!(
        refused > accepted,
        "the mutations hardly ever break a case?"
    );
}
