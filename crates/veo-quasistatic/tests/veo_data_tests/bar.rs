//! Tests of the `bar` benchmark set-up.

use nalgebra::Vector3;
use veo_quasistatic::bar::{
    self, Bar, CLAMP_LENGTH, LENGTH, NUM_LOAD_CASES, OBSERVATION_NOISE, POISSON, WIDTH, add_noise,
    nearest_points, nozzle_split, seeded_split, transfer_displacements, young_modulus,
};
use veo_quasistatic::data::DataError;

#[test]
fn default_bar_has_the_lattice_counts() {
    let bar = Bar::new(1).unwrap();
    assert_eq!(bar.len(), 81 * 17 * 17);
    let surface = bar.surface.iter().filter(|&&s| s).count();
    assert_eq!(surface, 81 * 17 * 17 - 79 * 15 * 15);
    // Lattice layers x = 0 and 2.5 mm.
    assert_eq!(bar.clamped.iter().filter(|&&c| c).count(), 2 * 17 * 17);
    assert_eq!(bar.poisson, POISSON);
}

/// Distance of `p` from the boundary of the bar (positive inside).
fn depth(p: &Vector3<f64>) -> f64 {
    let h = WIDTH / 2.0;
    p.x.min(LENGTH - p.x).min(h - p.y.abs()).min(h - p.z.abs())
}

#[test]
fn flags_and_normals_match_the_geometry() {
    let bar = Bar::new(2).unwrap();
    let h = bar.spacing;
    for i in 0..bar.len() {
        let p = bar.positions[i];
        let d = depth(&p);
        assert!(d >= -1e-15, "point {i} outside the bar: {p:?}");
        if bar.surface[i] {
            // Jitter keeps surface points on the faces.
            assert!(d.abs() < 1e-15, "surface point {i} at depth {d}");
            let n = bar.normals[i];
            assert!((n.norm() - 1.0).abs() < 1e-15);
            // The normal points out: stepping along it leaves the bar.
            assert!(depth(&(p + 1e-3 * n)) < 0.0, "point {i}: normal {n:?}");
        } else {
            // Interior points: at least (1 − 0.2) h from the boundary.
            assert!(d >= 0.8 * h - 1e-15, "interior point {i} at depth {d}");
            assert_eq!(bar.normals[i], Vector3::zeros());
        }
        if bar.clamped[i] {
            assert!(p.x < CLAMP_LENGTH, "clamped point {i} at x = {}", p.x);
        } else {
            assert!(p.x > CLAMP_LENGTH - 0.2 * h - 1e-12);
        }
    }
}

#[test]
fn young_modulus_has_the_two_bands() {
    assert_eq!(young_modulus(0.05), 50e3);
    assert_eq!(young_modulus(0.1), 10e3);
    assert_eq!(young_modulus(0.08), 50e3);
    assert_eq!(young_modulus(0.16), 250e3);
    assert_eq!(young_modulus(0.18), 50e3);
    let bar = Bar::new(3).unwrap();
    let (mut soft, mut stiff) = (0, 0);
    for (p, &e) in bar.positions.iter().zip(&bar.young) {
        let expected = if 0.08 < p.x && p.x < 0.12 {
            soft += 1;
            10e3
        } else if 0.15 < p.x && p.x < 0.18 {
            stiff += 1;
            250e3
        } else {
            50e3
        };
        assert_eq!(e, expected, "at x = {}", p.x);
    }
    // About 15 and 11 layers of 289 points.
    assert!((15 * 289 - 289..=15 * 289 + 289).contains(&soft), "{soft}");
    assert!(
        (11 * 289 - 289..=11 * 289 + 289).contains(&stiff),
        "{stiff}"
    );
}

#[test]
fn the_bar_is_deterministic_in_its_seed() {
    let (a, b, c) = (
        Bar::new(4).unwrap(),
        Bar::new(4).unwrap(),
        Bar::new(5).unwrap(),
    );
    assert_eq!(a, b);
    assert_ne!(a.positions, c.positions);
    assert_eq!(a.surface, c.surface);
    assert_eq!(a.clamped, c.clamped);
    assert_eq!(seeded_split(9), seeded_split(9));
    assert_eq!(
        add_noise(&a.positions, OBSERVATION_NOISE, 1).unwrap(),
        add_noise(&a.positions, OBSERVATION_NOISE, 1).unwrap()
    );
}

#[test]
fn load_cases_sweep_the_bar_with_the_nominal_beam_forces() {
    let bar = Bar::new(6).unwrap();
    let cases = bar.load_cases().unwrap();
    assert_eq!(cases.len(), NUM_LOAD_CASES);
    let areas = bar.areas();
    let second_moment = WIDTH.powi(4) / 12.0;
    let mut peaks = Vec::new();
    for (k, case) in cases.iter().enumerate() {
        let s = case.stream;
        assert!((0.03 - 1e-12..=0.19 + 1e-12).contains(&s.nozzle.x));
        assert!(s.magnitude > 0.0 && s.magnitude.is_finite());
        let expected_dir = if k.is_multiple_of(2) {
            -Vector3::z()
        } else {
            -Vector3::y()
        };
        assert_eq!(s.direction, expected_dir);
        let forces = bar.forces(case).unwrap();
        assert_eq!(
            forces,
            s.forces(&bar.positions, &bar.normals, &areas).unwrap()
        );
        let total: Vector3<f64> = forces.iter().sum();
        let a = s.nozzle.x;
        let beam = 6.0 * 50e3 * second_moment * case.nominal_peak / (a * a * (3.0 * LENGTH - a));
        assert!(
            (total.dot(&s.direction) - beam).abs() < 1e-9 * beam,
            "case {k}"
        );
        assert!((total - total.dot(&s.direction) * s.direction).norm() < 1e-9 * beam);
        // Only surface points facing the jet are loaded.
        for (i, f) in forces.iter().enumerate() {
            if *f != Vector3::zeros() {
                assert!(bar.surface[i] && bar.normals[i].dot(&s.direction) < 0.0);
            }
        }
        peaks.push(case.nominal_peak);
    }
    let lo = peaks.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = peaks.iter().copied().fold(0.0, f64::max);
    assert!(
        (lo - 0.01).abs() < 1e-12 && (hi - 0.04).abs() < 1e-12,
        "{lo} {hi}"
    );
}

#[test]
fn splits_of_the_load_cases() {
    let (train, test) = seeded_split(11);
    assert_eq!((train.len(), test.len()), (30, 10));
    assert!(train.iter().all(|k| !test.contains(k)));
    let bar = Bar::new(7).unwrap();
    let cases = bar.load_cases().unwrap();
    let (train, test) = nozzle_split(&cases);
    // x_k = 0.03 + 0.16 k/39 < 0.14 ⇔ k ≤ 26.
    assert_eq!(train, (0..27).collect::<Vec<_>>());
    assert_eq!(test, (27..40).collect::<Vec<_>>());
}

#[test]
fn a_finer_bar_transfers_onto_the_coarse_one() {
    let coarse = Bar::with_spacing(bar::SPACING, 0.0, 0).unwrap();
    let fine = Bar::with_spacing(bar::SPACING / 2.0, 0.0, 0).unwrap();
    assert_eq!(fine.len(), 161 * 33 * 33);
    // Without jitter every coarse point is a fine point.
    let nearest = nearest_points(&fine.positions, &coarse.positions).unwrap();
    for (i, &j) in nearest.iter().enumerate() {
        assert!((fine.positions[j] - coarse.positions[i]).norm() < 1e-15);
    }
    // A displacement field u(X) = (0, 0, X₀²) is carried over pointwise.
    let u = |p: &Vector3<f64>| Vector3::new(0.0, 0.0, p.x * p.x);
    let fine_deformed: Vec<_> = fine.positions.iter().map(|p| p + u(p)).collect();
    let observed =
        transfer_displacements(&fine.positions, &fine_deformed, &coarse.positions).unwrap();
    for (x, y) in coarse.positions.iter().zip(&observed) {
        assert!((y - (x + u(x))).norm() < 1e-15);
    }
    // Jittered coarse points pick a fine point within half a fine diagonal.
    let jittered = Bar::new(8).unwrap();
    let nearest = nearest_points(&fine.positions, &jittered.positions).unwrap();
    let half_diagonal = 0.5 * 3f64.sqrt() * bar::SPACING / 2.0;
    for (i, &j) in nearest.iter().enumerate() {
        assert!((fine.positions[j] - jittered.positions[i]).norm() <= half_diagonal + 1e-15);
    }
}

#[test]
fn observation_noise_has_the_requested_spread() {
    let bar = Bar::new(9).unwrap();
    let noisy = add_noise(&bar.positions, OBSERVATION_NOISE, 3).unwrap();
    let deltas: Vec<f64> = noisy
        .iter()
        .zip(&bar.positions)
        .flat_map(|(a, b)| (a - b).iter().copied().collect::<Vec<_>>())
        .collect();
    let n = deltas.len() as f64;
    let mean = deltas.iter().sum::<f64>() / n;
    let std = (deltas.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt();
    // 70k samples: the standard error of the mean is σ/265, of the std σ/375.
    assert!(
        mean.abs() < 5.0 * OBSERVATION_NOISE / 265.0,
        "mean {mean:e}"
    );
    assert!(
        (std / OBSERVATION_NOISE - 1.0).abs() < 5.0 / 375.0,
        "std {std:e}"
    );
    assert_ne!(
        noisy,
        add_noise(&bar.positions, OBSERVATION_NOISE, 4).unwrap()
    );
}

#[test]
fn bad_parameters_are_errors() {
    assert!(matches!(
        Bar::with_spacing(0.003, 0.0, 0),
        Err(DataError::InvalidParameter {
            name: "spacing",
            ..
        })
    ));
    assert!(matches!(
        Bar::with_spacing(-1.0, 0.0, 0),
        Err(DataError::InvalidParameter {
            name: "spacing",
            ..
        })
    ));
    assert!(matches!(
        Bar::with_spacing(0.0025, 0.5, 0),
        Err(DataError::InvalidParameter { name: "jitter", .. })
    ));
    assert!(matches!(
        add_noise(&[Vector3::zeros()], -1.0, 0),
        Err(DataError::InvalidParameter { name: "sigma", .. })
    ));
    assert!(matches!(
        nearest_points(&[], &[Vector3::zeros()]),
        Err(DataError::InvalidParameter { .. })
    ));
}
