// Side-by-side with Palabos (not part of the test suite): the Shan–Chen two-component
// step as MPLBM runs it (two D3Q19 lattices with ForcedShanChenD3Q19Descriptor,
// ShanChenMultiComponentProcessor3D, the dynamics of its ShanChen.cpp), on the lattices
// of `cargo bench --bench lbm`'s two-component lines: a periodic n³ box with two layers
// along x (densities 2.04 / 0.058, G = 0.9, τ = 1, body force 1e-6 along x), or the
// same box holding a simple-cubic array of spheres (unit cell of `cell` nodes, solid
// fraction `phi`; a node is solid when its centre is inside a sphere — the voxelisation
// of lbdem's `structure::voxelize`), solid nodes next to fluid bounce back, the others
// have no dynamics (MPLBM's labels 1 and 2). Prints MLUPS (fluid and solid nodes).
//
// usage: sc_bench N STEPS DYNAMICS [CELL PHI]
//   DYNAMICS: bgk (ExternalMomentBGKdynamics) or regularized
//             (ExternalMomentRegularizedBGKdynamics, MPLBM's choice)
#include "palabos3D.h"
#include "palabos3D.hh"

#include <chrono>
#include <cstdlib>
#include <iostream>
#include <string>

using namespace plb;
typedef double T;
#define DESCRIPTOR descriptors::ForcedShanChenD3Q19Descriptor

class Layers : public OneCellIndexedFunctional3D<T, DESCRIPTOR> {
public:
    Layers(plint nx_, bool first_) : nx(nx_), first(first_) {}
    Layers* clone() const { return new Layers(*this); }
    virtual void execute(plint iX, plint, plint, Cell<T, DESCRIPTOR>& cell) const {
        bool lower = iX < nx / 2;
        T rho = (lower == first) ? 2.04 : 0.058;
        iniCellAtEquilibrium(cell, rho, Array<T, 3>(0., 0., 0.));
    }
private:
    plint nx;
    bool first;
};

/// The simple-cubic array's labels (see `main`).
class Labels : public BoxProcessingFunctional3D_S<int> {
public:
    Labels(plint n_, plint cell_, double phi) : n(n_), cell(cell_),
        r(cell_ * std::cbrt(3.0 * phi / (4.0 * 3.14159265358979323846))) {}
    Labels* clone() const { return new Labels(*this); }
    bool inside(plint x, plint y, plint z) const {
        auto d = [&](plint i) {
            double c = double(((i % cell) + cell) % cell) + 0.5 - 0.5 * cell;
            return c * c;
        };
        return d(x) + d(y) + d(z) < r * r;
    }
    virtual void process(Box3D domain, ScalarField3D<int>& field) {
        Dot3D at = field.getLocation();
        for (plint iX = domain.x0; iX <= domain.x1; ++iX)
            for (plint iY = domain.y0; iY <= domain.y1; ++iY)
                for (plint iZ = domain.z0; iZ <= domain.z1; ++iZ) {
                    plint x = iX + at.x, y = iY + at.y, z = iZ + at.z;
                    int label = 0;
                    if (inside(x, y, z)) {
                        label = 2;
                        for (int dz = -1; dz <= 1; ++dz)
                            for (int dy = -1; dy <= 1; ++dy)
                                for (int dx = -1; dx <= 1; ++dx)
                                    if (!inside(x + dx + n, y + dy + n, z + dz + n)) label = 1;
                    }
                    field.get(iX, iY, iZ) = label;
                }
    }
    virtual void getTypeOfModification(std::vector<modif::ModifT>& modified) const {
        modified[0] = modif::staticVariables;
    }
private:
    plint n, cell;
    double r;
};

int main(int argc, char* argv[]) {
    plbInit(&argc, &argv);
    if (argc < 4) {
        pcout << "usage: sc_bench N STEPS bgk|regularized [CELL PHI]" << std::endl;
        return 1;
    }
    const plint n = std::atoi(argv[1]);
    const plint steps = std::atoi(argv[2]);
    const bool regularized = std::string(argv[3]) == "regularized";
    const plint cell = argc > 5 ? std::atoi(argv[4]) : 0;
    const double phi = argc > 5 ? std::atof(argv[5]) : 0.0;
    const T omega = 1.0, G = 0.9;
    auto dynamics = [&]() -> Dynamics<T, DESCRIPTOR>* {
        if (regularized) return new ExternalMomentRegularizedBGKdynamics<T, DESCRIPTOR>(omega);
        return new ExternalMomentBGKdynamics<T, DESCRIPTOR>(omega);
    };
    MultiBlockLattice3D<T, DESCRIPTOR> water(n, n, n, dynamics());
    MultiBlockLattice3D<T, DESCRIPTOR> oil(n, n, n, dynamics());
    water.periodicity().toggleAll(true);
    oil.periodicity().toggleAll(true);
    std::vector<MultiBlockLattice3D<T, DESCRIPTOR>*> lattices;
    lattices.push_back(&oil);
    lattices.push_back(&water);
    std::vector<T> omegas(2, omega);
    integrateProcessingFunctional(new ShanChenMultiComponentProcessor3D<T, DESCRIPTOR>(G, omegas),
                                  water.getBoundingBox(), lattices, 1);
    plint solid = 0;
    if (cell > 0) {
        // The labels as MPLBM's geometry files give them: 0 fluid, 1 solid next to
        // fluid (bounce-back), 2 solid inside (no dynamics).
        MultiScalarField3D<int> geometry(n, n, n);
        applyProcessingFunctional(new Labels(n, cell, phi), geometry.getBoundingBox(), geometry);
        defineDynamics(water, geometry, new BounceBack<T, DESCRIPTOR>(0.), 1);
        defineDynamics(oil, geometry, new BounceBack<T, DESCRIPTOR>(0.), 1);
        defineDynamics(water, geometry, new NoDynamics<T, DESCRIPTOR>(), 2);
        defineDynamics(oil, geometry, new NoDynamics<T, DESCRIPTOR>(), 2);
        Labels labels(n, cell, phi);
        for (plint z = 0; z < n; ++z)
            for (plint y = 0; y < n; ++y)
                for (plint x = 0; x < n; ++x) solid += labels.inside(x, y, z);
    }
    applyIndexed(water, water.getBoundingBox(), new Layers(n, true));
    applyIndexed(oil, oil.getBoundingBox(), new Layers(n, false));
    setExternalVector(water, water.getBoundingBox(), DESCRIPTOR<T>::ExternalField::forceBeginsAt,
                      Array<T, 3>(1e-6, 0., 0.));
    setExternalVector(oil, oil.getBoundingBox(), DESCRIPTOR<T>::ExternalField::forceBeginsAt,
                      Array<T, 3>(1e-6, 0., 0.));
    water.initialize();
    oil.initialize();
    for (int i = 0; i < 2; ++i) {
        water.collideAndStream();
        oil.collideAndStream();
    }
    auto t0 = std::chrono::steady_clock::now();
    for (plint i = 0; i < steps; ++i) {
        water.collideAndStream();
        oil.collideAndStream();
    }
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double nodes = double(n) * n * n;
    pcout << "palabos shan-chen " << (regularized ? "regularized" : "bgk") << " " << n << "^3";
    if (cell > 0) pcout << " sc array cell " << cell << " phi " << phi << " (" << solid << " solid nodes)";
    pcout << ": " << steps << " steps in " << s << " s, " << nodes * steps / s / 1e6
          << " MLUPS; mean water density " << computeAverageDensity(water) << std::endl;
    return 0;
}
