//! A SIMD vector of `f32` lanes as the kernels see it, and its scalar level (one lane,
//! `f32::mul_add`); the x86 levels are in [`super::x86`].

/// One SIMD vector of `f32` lanes and the operations the kernels use.
pub(super) trait Lanes: Copy + 'static {
    const W: usize;
    unsafe fn zero() -> Self;
    unsafe fn splat(x: f32) -> Self;
    unsafe fn load(p: *const f32) -> Self;
    unsafe fn store(self, p: *mut f32);
    /// `a * b + self`, rounded once.
    unsafe fn fma(self, a: Self, b: Self) -> Self;
    unsafe fn add(self, b: Self) -> Self;
    /// `self` where `gate > 0` or `gate` is NaN, else 0.
    unsafe fn keep_positive(self, gate: Self) -> Self;
}

impl Lanes for f32 {
    const W: usize = 1;
    unsafe fn zero() -> Self {
        0.0
    }
    unsafe fn splat(x: f32) -> Self {
        x
    }
    unsafe fn load(p: *const f32) -> Self {
        unsafe { *p }
    }
    unsafe fn store(self, p: *mut f32) {
        unsafe { *p = self }
    }
    unsafe fn fma(self, a: Self, b: Self) -> Self {
        a.mul_add(b, self)
    }
    unsafe fn add(self, b: Self) -> Self {
        self + b
    }
    unsafe fn keep_positive(self, gate: Self) -> Self {
        if gate.is_nan() || gate > 0.0 {
            self
        } else {
            0.0
        }
    }
}
