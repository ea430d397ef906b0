//! Measurement noise on an agent's own position (`[disturbance] position_noise`,
//! docs/spec.md "Beyond the paper"). The draw is a pure function of (seed, agent, tick):
//! every mode evaluates it at its own moment, in its own process, and still gets the same
//! numbers, so that in-process and lockstep stay byte-identical with noise on.

use nalgebra::SVector;
use rand::RngCore;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// 32-bit words of the stream each (agent, tick) owns: room for two Box-Muller pairs
/// (four uniforms of 64 bits), enough for three axes.
const WORDS_PER_TICK: u128 = 8;

/// A uniform in (0, 1], never 0, so that its logarithm is finite.
fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    1.0 - (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `D` standard normal draws for agent `id` at tick `k`: the ChaCha stream `id` of `seed`,
/// positioned at the tick's own words, through Box-Muller (a fixed number of uniforms per
/// draw, unlike rejection samplers, which is what makes the position seekable).
pub fn standard_normals<const D: usize>(seed: u64, id: usize, k: u64) -> SVector<f64, D> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id as u64);
    rng.set_word_pos(k as u128 * WORDS_PER_TICK);
    let mut out = SVector::<f64, D>::zeros();
    let mut axis = 0;
    while axis < D {
        let (u1, u2) = (uniform(&mut rng), uniform(&mut rng));
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        out[axis] = r * c;
        if axis + 1 < D {
            out[axis + 1] = r * s;
        }
        axis += 2;
    }
    out
}

/// What agent `id` measures of its own state `x` at tick `k`: the position components
/// (the first `D`) plus Gaussian noise of standard deviation `std`; the velocity exact.
/// `std = 0` returns `x` untouched (no draw at all).
pub fn measured<const D: usize, const N: usize>(
    x: &SVector<f64, N>,
    std: f64,
    seed: u64,
    id: usize,
    k: u64,
) -> SVector<f64, N> {
    if std == 0.0 {
        return *x;
    }
    let z = standard_normals::<D>(seed, id, k);
    let mut m = *x;
    for a in 0..D {
        m[a] += std * z[a];
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_draw_depends_only_on_seed_agent_and_tick() {
        let a = standard_normals::<3>(7, 2, 1000);
        // any order of evaluation gives the same numbers
        let _ = standard_normals::<3>(7, 2, 999);
        assert_eq!(standard_normals::<3>(7, 2, 1000), a);
        assert_ne!(standard_normals::<3>(7, 3, 1000), a);
        assert_ne!(standard_normals::<3>(8, 2, 1000), a);
        assert_ne!(standard_normals::<3>(7, 2, 1001), a);
    }

    #[test]
    fn the_draws_are_standard_normal() {
        let n = 20_000u64;
        let (mut sum, mut sq) = (0.0, 0.0);
        for k in 0..n {
            let z = standard_normals::<2>(1, 1, k);
            sum += z[0] + z[1];
            sq += z[0] * z[0] + z[1] * z[1];
        }
        let m = sum / (2 * n) as f64;
        let var = sq / (2 * n) as f64 - m * m;
        // 40,000 draws: the mean's standard error is 0.005, the variance's 0.007
        assert!(m.abs() < 0.025, "mean {m}");
        assert!((var - 1.0).abs() < 0.035, "variance {var}");
    }

    #[test]
    fn only_the_position_is_noisy() {
        let x = nalgebra::Vector4::new(1.0, 2.0, 0.5, -0.5);
        assert_eq!(measured::<2, 4>(&x, 0.0, 1, 1, 5), x);
        let m = measured::<2, 4>(&x, 0.01, 1, 1, 5);
        assert_ne!(m[0], x[0]);
        assert_ne!(m[1], x[1]);
        assert_eq!((m[2], m[3]), (x[2], x[3]));
        assert!((m - x).amax() < 0.1);
    }
}
