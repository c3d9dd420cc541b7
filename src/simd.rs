//! The SIMD level of our own kernels (DTW, the DQN update's and CDS's matrix products,
//! the optimizer), detected once or forced with the `DQAAS_SIMD` environment variable
//! (`scalar`, `avx2` or `avx512`).
//!
//! Our kernels give the same bits at every level: vectors run across independent
//! outputs, so each lane does the scalar code's operations in the scalar code's order
//! (see [`crate::learn::kernels`] for the products' fused multiply-adds). Forcing a level
//! changes speed only; `tests/integration/numerics.rs` checks that on every level the machine has.
//! burn's own products (tracked tensors, acting of the DQN family) are `gemm`'s, pinned
//! to its AVX2+FMA kernels (see [`crate::learn::linalg`]), which this variable does not
//! change.

use std::fmt;
use std::sync::OnceLock;

/// The environment variable that forces a level.
pub const ENV_VAR: &str = "DQAAS_SIMD";

/// A kernel level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Baseline x86-64 (SSE2) or the target's plain code.
    Scalar,
    /// AVX2 with FMA (x86-64-v3).
    Avx2,
    /// AVX-512 F/VL (x86-64-v4).
    Avx512,
}

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// The name `DQAAS_SIMD` takes.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Whether this CPU runs the level.
    pub fn available(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => {
                Level::Avx2.available()
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The levels this CPU runs, lowest first.
    pub fn available_levels() -> Vec<Level> {
        Level::ALL.into_iter().filter(|l| l.available()).collect()
    }

    /// The highest level this CPU runs.
    pub fn detected() -> Level {
        *Level::available_levels()
            .last()
            .expect("scalar always runs")
    }
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `DQAAS_SIMD` holds no level this CPU runs.
#[derive(Debug, thiserror::Error)]
#[error("{ENV_VAR}={value:?}: {reason}; expected one of {expected} (or unset: the highest)")]
pub struct LevelError {
    value: String,
    reason: &'static str,
    expected: String,
}

/// The level `value` (the variable's text) asks for.
pub fn parse(value: &str) -> Result<Level, LevelError> {
    let expected = Level::available_levels()
        .iter()
        .map(|l| l.name())
        .collect::<Vec<_>>()
        .join(", ");
    let err = |reason| LevelError {
        value: value.to_string(),
        reason,
        expected: expected.clone(),
    };
    let level = Level::ALL
        .into_iter()
        .find(|l| l.name() == value.trim().to_ascii_lowercase())
        .ok_or_else(|| err("not a level"))?;
    if level.available() {
        Ok(level)
    } else {
        Err(err("this CPU does not run it"))
    }
}

/// The level from the environment: `Ok(None)` when unset.
pub fn from_env() -> Result<Option<Level>, LevelError> {
    match std::env::var(ENV_VAR) {
        Ok(v) if !v.trim().is_empty() => parse(&v).map(Some),
        _ => Ok(None),
    }
}

/// The level our kernels run at: forced by `DQAAS_SIMD`, else the highest available.
/// An invalid variable (the CLI rejects it at start-up with [`from_env`]) falls back to
/// the highest level.
pub fn level() -> Level {
    static LEVEL: OnceLock<Level> = OnceLock::new();
    *LEVEL.get_or_init(|| from_env().ok().flatten().unwrap_or_else(Level::detected))
}

/// Defines `$name` running the `#[inline(always)]` body `$body` compiled for the level
/// [`level`] picks.
macro_rules! leveled {
    ($(#[$doc:meta])* fn $name:ident<$(const $c:ident: usize),*>($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $body:ident;) => {
        $(#[$doc])*
        fn $name<$(const $c: usize),*>($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
                unsafe fn v4<$(const $c: usize),*>($($arg: $ty),*) $(-> $ret)? {
                    $body::<$($c),*>($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn v3<$(const $c: usize),*>($($arg: $ty),*) $(-> $ret)? {
                    $body::<$($c),*>($($arg),*)
                }
                match $crate::simd::level() {
                    // SAFETY: `level` only returns a level the CPU runs.
                    $crate::simd::Level::Avx512 => return unsafe { v4::<$($c),*>($($arg),*) },
                    // SAFETY: as above.
                    $crate::simd::Level::Avx2 => return unsafe { v3::<$($c),*>($($arg),*) },
                    $crate::simd::Level::Scalar => {}
                }
            }
            $body::<$($c),*>($($arg),*)
        }
    };
}
pub(crate) use leveled;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_levels_and_rejects_others() {
        assert_eq!(parse("scalar").unwrap(), Level::Scalar);
        assert_eq!(
            parse(" AVX2 ").ok(),
            Level::Avx2.available().then_some(Level::Avx2)
        );
        let err = parse("sse9").unwrap_err().to_string();
        assert!(err.contains("DQAAS_SIMD=\"sse9\": not a level"), "{err}");
        assert!(err.contains("scalar"), "{err}");
    }
}
