//! Particle store: every array keeps its length through permutation, concatenation, the
//! Hilbert re-sort and a whole run, and gas stays first.

use galforge::math::Vec3;
use galforge::particles::reorder::{hilbert_permutation, is_type_preserving};
use galforge::particles::{Common, Gas, Particles};

fn particles(n_gas: usize, n_dm: usize) -> Particles {
    let n = n_gas + n_dm;
    let mut all = Common::with_len(n);
    for i in 0..n {
        all.pos[i] = Vec3::new((i as f64 * 0.713).fract(), (i as f64 * 0.377).fract(), (i as f64 * 0.159).fract());
    }
    let mut gas = Gas::with_len(n_gas);
    gas.density = vec![1.0; n_gas];
    gas.h = (0..n_gas).map(|k| k as f64).collect();
    Particles::new(n_gas, all, gas)
}

#[test]
fn lengths_agree_after_every_operation() {
    let mut p = particles(40, 60);
    p.check_lengths().unwrap();
    let perm = hilbert_permutation(&p.all.pos, &p.type_ranges());
    assert!(is_type_preserving(&perm, &p.type_ranges()));
    let ids_before: Vec<u64> = p.all.id.clone();
    let h_of_id: Vec<(u64, f64)> = (0..40).map(|k| (p.all.id[k], p.gas.h[k])).collect();
    p.permute(&perm);
    p.check_lengths().unwrap();
    // the gas-only arrays moved with their particles
    for k in 0..40 {
        let want = h_of_id.iter().find(|(id, _)| *id == p.all.id[k]).unwrap().1;
        assert_eq!(p.gas.h[k], want);
    }
    let mut a = ids_before.clone();
    let mut b = p.all.id.clone();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    let q = p.clone().concat(particles(5, 7));
    q.check_lengths().unwrap();
    assert_eq!((q.n_gas, q.n_dm()), (45, 67));
    assert_eq!(q.gas.u.len(), 45);
}

#[test]
fn hilbert_order_is_spatially_coherent() {
    // along the sorted order, consecutive particles are much closer than random pairs
    let p = particles(0, 4096);
    let perm = hilbert_permutation(&p.all.pos, &p.type_ranges());
    let step = |order: &[usize]| -> f64 {
        order.windows(2).map(|w| (p.all.pos[w[0]] - p.all.pos[w[1]]).norm()).sum::<f64>() / (order.len() - 1) as f64
    };
    let identity: Vec<usize> = (0..4096).collect();
    let (sorted, raw) = (step(&perm), step(&identity));
    println!("mean step along Hilbert order {sorted:.4}, along input order {raw:.4}");
    assert!(sorted < 0.2 * raw);
}

/// Gas read with its SPH arrays keeps them when dark matter is appended (the reader's
/// `gas.concat(dm)`), and an array one gas side lacks is dropped rather than misaligned.
#[test]
fn concatenating_dark_matter_keeps_the_gas_arrays() {
    let gas = particles(10, 0);
    let dm = particles(0, 5);
    let q = gas.clone().concat(dm.clone());
    q.check_lengths().unwrap();
    assert_eq!(q.gas.h, gas.gas.h);
    assert_eq!(q.gas.density, gas.gas.density);
    let r = dm.concat(gas.clone());
    assert_eq!(r.gas.h, gas.gas.h);
    let mut bare = particles(3, 0);
    bare.gas.h.clear();
    let s = gas.concat(bare);
    s.check_lengths().unwrap();
    assert!(s.gas.h.is_empty());
    assert_eq!(s.gas.density.len(), 13);
}
