//! Writes the bundled example data under `examples/data/`: free-surface velocity profiles
//! shaped like the reference study's four experiments (Table 4: thickness, Hugoniot
//! free-surface velocity, 10–90 rise time and shock velocity), a noisy displacement record
//! for `shockdic spline`, and the study's Table 4 as a `shockdic fit` input.
//!
//! Run: `cargo run --release --example study_profiles` (deterministic: fixed seeds).
//!
//! Each profile is an erf rise `u_fs = H·½(1 + erf((t − t_m)/(√2 s)))` whose 10 % point is
//! at `h/U_s` and whose 10–90 time is `Δt = 2·1.2816 s`, plus a mild rounding-off bump
//! after the rise (the study's "rounding off" region) and Gaussian noise of 1 % of H.
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Φ⁻¹(0.9): the erf profile's 10 % and 90 % points lie ±1.2816 s from its centre.
const Z90: f64 = 1.281_551_565_544_600_4;

struct Exp {
    name: &'static str,
    thickness_m: f64,
    ufs_mps: f64,
    rise_s: f64,
    us_mps: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let exps = [
        Exp {
            name: "mg-gpc-1",
            thickness_m: 9.03e-3,
            ufs_mps: 450.0,
            rise_s: 1000e-9,
            us_mps: 3220.0,
        },
        Exp {
            name: "mg-gpc-2",
            thickness_m: 6.23e-3,
            ufs_mps: 500.0,
            rise_s: 900e-9,
            us_mps: 3280.0,
        },
        Exp {
            name: "al-gpc",
            thickness_m: 6.89e-3,
            ufs_mps: 746.0,
            rise_s: 600e-9,
            us_mps: 3470.0,
        },
        Exp {
            name: "cu-gpc",
            thickness_m: 7.34e-3,
            ufs_mps: 1150.0,
            rise_s: 330e-9,
            us_mps: 3750.0,
        },
    ];
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data");
    std::fs::create_dir_all(&dir)?;
    let dt = 100e-9;
    let n = 128;
    for (k, e) in exps.iter().enumerate() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2021 + k as u64);
        let noise = Normal::new(0.0, 0.01 * e.ufs_mps)?;
        let s = e.rise_s / (2.0 * Z90);
        let ta = e.thickness_m / e.us_mps;
        let tm = ta + Z90 * s;
        let mut out = String::from("t,ufs\n");
        let mut disp = String::from("t,value\n");
        let mut w = 0.0;
        let mut prev = 0.0;
        for i in 0..n {
            let t = i as f64 * dt;
            let rise = 0.5 * (1.0 + libm::erf((t - tm) / (std::f64::consts::SQRT_2 * s)));
            // Rounding-off: a bump of 3 % of H just after the rise, decaying within ~1 µs.
            let bump = 0.03 * (-((t - tm - 2.0 * e.rise_s) / 0.4e-6).powi(2)).exp();
            let v = e.ufs_mps * (rise + bump * rise);
            let vn = v + noise.sample(&mut rng);
            out.push_str(&format!("{t:.9e},{vn:.3}\n"));
            // Displacement of the free surface by the trapezoid rule on the clean profile,
            // plus 2 µm of DIC-like noise.
            if i > 0 {
                w += 0.5 * (v + prev) * dt;
            }
            prev = v;
            let wn = w + Normal::new(0.0, 2e-6)?.sample(&mut rng);
            disp.push_str(&format!("{t:.9e},{wn:.9e}\n"));
        }
        std::fs::write(dir.join(format!("{}-profile.csv", e.name)), out)?;
        if e.name == "al-gpc" {
            std::fs::write(dir.join("al-gpc-displacement.csv"), disp)?;
        }
    }
    // Table 4 of the study, as published (stress rounded to 0.1 GPa by the study); the
    // strain-rate column is left empty so that `fit` computes it from eq. 5.
    let mut table =
        String::from("name,up_mps,shock_velocity_mps,stress_pa,rise_time_s,strain_rate_per_s\n");
    for (e, sigma) in exps.iter().zip([1.1e9, 1.2e9, 1.9e9, 3.1e9]) {
        table.push_str(&format!(
            "{},{},{},{:e},{:e},\n",
            e.name.to_uppercase(),
            e.ufs_mps / 2.0,
            e.us_mps,
            sigma,
            e.rise_s
        ));
    }
    std::fs::write(dir.join("table4.csv"), table)?;
    println!("wrote {}", dir.display());
    Ok(())
}
