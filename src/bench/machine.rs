//! The machine and build a speed figure was measured on, recorded beside it in every
//! `bench … --format json` report so that a figure carries over to another machine only with
//! its peak.

use serde::Serialize;

/// CPU, its SIMD flags and the vector path of this build.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// `model name` of `/proc/cpuinfo` ("unknown" where there is none).
    pub cpu_model: String,
    /// Logical CPUs the process may use.
    pub logical_cpus: usize,
    /// The SIMD flags the CPU reports at run time, of those that matter here (`sse4.2`,
    /// `avx`, `avx2`, `fma`, `avx512f`, `avx512bw`, `avx512vl`).
    pub flags: Vec<String>,
    /// The vector path the deterministic kernels were compiled for: `avx512f` (an x86-64-v4
    /// build), `avx2+fma` (the default x86-64-v3 build) or `portable`.
    pub isa_path: String,
}

/// This machine and build.
pub fn this() -> Machine {
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let logical_cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    #[allow(unused_mut)]
    let mut flags: Vec<String> = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        macro_rules! detect {
            ($($f:tt),*) => {
                $(if std::is_x86_feature_detected!($f) {
                    flags.push($f.to_string());
                })*
            };
        }
        detect!("sse4.2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl");
    }
    Machine {
        cpu_model,
        logical_cpus,
        flags,
        isa_path: isa_path().into(),
    }
}

/// The build's vector path (see [`Machine::isa_path`]).
pub fn isa_path() -> &'static str {
    if cfg!(all(target_arch = "x86_64", target_feature = "avx512f")) {
        "avx512f"
    } else if cfg!(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    )) {
        "avx2+fma"
    } else {
        "portable"
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_isa_path_is_the_builds_and_its_flags_are_the_cpus() {
        let m = super::this();
        assert!(m.logical_cpus >= 1);
        // A build for a vector path runs only where the CPU has it.
        match m.isa_path.as_str() {
            "avx512f" => assert!(m.flags.iter().any(|f| f == "avx512f")),
            "avx2+fma" => assert!(["avx2", "fma"]
                .iter()
                .all(|x| m.flags.iter().any(|f| f == x))),
            other => assert_eq!(other, "portable"),
        }
    }
}
