//! Koiter energy assembly throughput: value + gradient + Hessian scattered
//! into the sparse matrix, on 10k- and 100k-face meshes, one thread and all
//! threads; and one Newton iteration's linear algebra on a 5k-vertex disk.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use geom_common::TriMesh;
use geom_common::assembly::{Assembler, HessianPattern, PsdProjection};
use geom_common::generators::{self, DiagonalPattern};
use geom_common::linear_solver::SparseCholesky;
use shell_koiter::{KoiterShell, MidEdgeNormals, ShellRestState, StVK};

/// A grid of about `faces` faces, bent so every bending term is non-zero.
fn bent_grid(faces: usize) -> (TriMesh, Vec<f64>) {
    let n = ((faces / 2) as f64).sqrt().round() as usize;
    let mesh = generators::grid(1.0, 1.0, n, n, DiagonalPattern::Fixed).unwrap();
    let x = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, 0.2 * (3.0 * p.x).sin() * (2.0 * p.y).cos()])
        .collect();
    (mesh, x)
}

fn assembly(c: &mut Criterion) {
    let mut group = c.benchmark_group("koiter_value_gradient_hessian");
    group.sample_size(10);
    for faces in [10_000, 100_000] {
        let (mesh, x) = bent_grid(faces);
        let rest = ShellRestState::from_rest_mesh(
            &mesh,
            MidEdgeNormals::AreaWeighted,
            1e-3,
            StVK::new(1e6, 0.3),
        )
        .unwrap();
        let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
        let pattern = HessianPattern::new(&energy, x.len());
        let mut values = pattern.new_values();
        let mut grad = vec![0.0; x.len()];
        let mut assembler = Assembler::new(pattern);
        group.throughput(Throughput::Elements(mesh.num_faces() as u64));
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            group.bench_with_input(
                BenchmarkId::new(format!("{threads}_threads"), mesh.num_faces()),
                &threads,
                |b, _| {
                    b.iter(|| {
                        pool.install(|| {
                            assembler.value_gradient_hessian_into(
                                &energy,
                                &x,
                                PsdProjection::None,
                                &mut grad,
                                &mut values,
                            )
                        })
                    })
                },
            );
        }
    }
    group.finish();
}

fn newton_iteration(c: &mut Criterion) {
    // The disk-to-sphere mesh of the benchmark scene (40 rings, 4921
    // vertices) at a curved state: assembly + numeric factorisation + solve.
    let mesh = generators::disk(1.0, 40).unwrap();
    let x: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| [p.x, p.y, 0.5 * (p.x * p.x + p.y * p.y)])
        .collect();
    let rest = ShellRestState::from_rest_mesh(
        &mesh,
        MidEdgeNormals::AreaWeighted,
        1e-2,
        StVK::new(1e5, 0.3),
    )
    .unwrap();
    let energy = KoiterShell::new(&mesh, rest, MidEdgeNormals::AreaWeighted);
    // Pin the centre vertex so the Hessian has no rigid translations; the
    // shift handles the remaining rotations as in a Newton step.
    let pattern = HessianPattern::with_removed_dofs(&energy, x.len(), &[0, 1, 2]);
    let mut cholesky = SparseCholesky::from_pattern(&pattern).unwrap();
    let mut values = pattern.new_values();
    let mut grad = vec![0.0; x.len()];
    let mut rhs = vec![0.0; pattern.num_free()];
    let mut assembler = Assembler::new(pattern);
    let mut group = c.benchmark_group("koiter_newton_iteration");
    group.sample_size(10);
    group.bench_function("disk_4921_vertices", |b| {
        b.iter(|| {
            assembler.value_gradient_hessian_into(
                &energy,
                &x,
                PsdProjection::None,
                &mut grad,
                &mut values,
            );
            // Mass-like regularisation so the factorisation always succeeds,
            // as the inertia term does in a time step.
            for &slot in assembler.pattern().diagonal_slots() {
                values[slot] += 1e3;
            }
            cholesky.factor(&values).unwrap();
            assembler.pattern().gather_free(&grad, &mut rhs);
            cholesky.solve_in_place(&mut rhs);
            rhs[0]
        })
    });
    group.finish();
}

criterion_group!(benches, assembly, newton_iteration);
criterion_main!(benches);
