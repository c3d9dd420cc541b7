//! The CPU a measurement ran on: its model, the SIMD flags that pick matmul kernels, and
//! the kernel level the build uses.

/// The kernels the other matmuls of this build run: `burn-flex` is built without its
/// `x86-v4` feature, so `gemm` uses the same AVX2+FMA kernels (and rounds the same way) on
/// AVX2 and AVX-512 CPUs.
pub const MATMUL_KERNELS: &str = "gemm AVX2+FMA kernels (pinned: burn-flex without x86-v4)";

/// What `/proc/cpuinfo` says of the first processor.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Cpu {
    /// `model name`, or `unknown CPU` where it cannot be read.
    pub model: String,
    /// Has AVX2.
    pub avx2: bool,
    /// Has FMA3.
    pub fma: bool,
    /// Has AVX-512 F.
    pub avx512f: bool,
    /// `cpu MHz` as the kernel reports it (0 where unknown).
    pub mhz: f64,
}

impl Cpu {
    /// Reads `/proc/cpuinfo` (on other systems: what the compiler's feature detection
    /// says, without a model name).
    pub fn detect() -> Self {
        match std::fs::read_to_string("/proc/cpuinfo") {
            Ok(text) => Self::parse(&text),
            Err(_) => Self {
                model: "unknown CPU".into(),
                ..Self::from_runtime()
            },
        }
    }

    /// The fields of the first processor block of a `/proc/cpuinfo` text.
    pub fn parse(cpuinfo: &str) -> Self {
        let field = |key: &str| {
            cpuinfo
                .lines()
                .take_while(|l| !l.trim().is_empty())
                .find_map(|l| {
                    let (k, v) = l.split_once(':')?;
                    (k.trim() == key).then(|| v.trim().to_string())
                })
        };
        let flags = field("flags").unwrap_or_default();
        let has = |f: &str| flags.split_whitespace().any(|x| x == f);
        Self {
            model: field("model name").unwrap_or_else(|| "unknown CPU".into()),
            avx2: has("avx2"),
            fma: has("fma"),
            avx512f: has("avx512f"),
            mhz: field("cpu MHz").and_then(|v| v.parse().ok()).unwrap_or(0.0),
        }
    }

    #[cfg(target_arch = "x86_64")]
    fn from_runtime() -> Self {
        Self {
            model: String::new(),
            avx2: std::arch::is_x86_feature_detected!("avx2"),
            fma: std::arch::is_x86_feature_detected!("fma"),
            avx512f: std::arch::is_x86_feature_detected!("avx512f"),
            mhz: 0.0,
        }
    }

    #[cfg(not(target_arch = "x86_64"))]
    fn from_runtime() -> Self {
        Self::default()
    }

    /// The SIMD flags present, space-separated (`avx2 fma avx512f`), or `none of avx2,
    /// fma, avx512f`.
    pub fn simd_flags(&self) -> String {
        let on: Vec<&str> = [
            ("avx2", self.avx2),
            ("fma", self.fma),
            ("avx512f", self.avx512f),
        ]
        .into_iter()
        .filter_map(|(name, yes)| yes.then_some(name))
        .collect();
        if on.is_empty() {
            "none of avx2, fma, avx512f".into()
        } else {
            on.join(" ")
        }
    }

    /// The f32 peak of one core with AVX2+FMA kernels at the reported clock: two 8-lane
    /// FMA units, 32 FLOP per cycle (0 when the clock is unknown).
    pub fn avx2_fma_peak_gflops(&self) -> f64 {
        32.0 * self.mhz / 1e3
    }
}

impl std::fmt::Display for Cpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "CPU: {} ({}); dqaas kernels (DTW, DQN update, CDS outside autodiff) at {}; other matmuls: {MATMUL_KERNELS}",
            self.model,
            self.simd_flags(),
            crate::simd::level()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_first_processor() {
        let text = "processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Processor\ncpu MHz\t\t: 2600.000\n\
                    flags\t\t: fpu sse2 fma avx2 avx512f avx512dq\n\nprocessor\t: 1\nmodel name\t: Other\n";
        let cpu = Cpu::parse(text);
        assert_eq!(cpu.model, "Intel(R) Xeon(R) Processor");
        assert!(cpu.avx2 && cpu.fma && cpu.avx512f);
        assert_eq!(cpu.simd_flags(), "avx2 fma avx512f");
        assert!((cpu.avx2_fma_peak_gflops() - 83.2).abs() < 1e-9);
        let amd = Cpu::parse("model name : AMD EPYC\nflags : sse2 avx2 fma\n");
        assert!(!amd.avx512f);
        assert_eq!(amd.simd_flags(), "avx2 fma");
    }
}
