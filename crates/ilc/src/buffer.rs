//! Fixed-capacity storage for one cycle of samples.

/// One cycle of `N` samples of `f64`, stored inline (no allocation). `const fn new()` so a
/// buffer (or a [`crate::Learner`] made of them) can live in a `static`.
///
/// Reads and writes never panic: [`CycleBuffer::get`] returns `None` past the end and writes
/// past the end are refused.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleBuffer<const N: usize> {
    data: [f64; N],
}

impl<const N: usize> Default for CycleBuffer<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> CycleBuffer<N> {
    /// All zeros.
    pub const fn new() -> Self {
        Self { data: [0.0; N] }
    }

    /// Zeroes the buffer at `p` in place (no `N`-sized temporary on the stack).
    ///
    /// # Safety
    /// `p` must be valid for writes of `Self` and properly aligned; it may point to
    /// uninitialised memory (all-zero bytes are the valid value: N samples of 0.0).
    pub unsafe fn zero_in_place(p: *mut Self) {
        // SAFETY: the caller guarantees `p` is valid and aligned for one `Self`.
        unsafe { p.write_bytes(0, 1) };
    }

    /// Capacity `N`.
    pub const fn capacity(&self) -> usize {
        N
    }

    /// Sample `i`, or `None` if `i >= N`.
    #[inline]
    pub fn get(&self, i: usize) -> Option<f64> {
        self.data.get(i).copied()
    }

    /// Stores `v` at `i`; returns false (and stores nothing) if `i >= N`.
    #[inline]
    pub fn set(&mut self, i: usize, v: f64) -> bool {
        match self.data.get_mut(i) {
            Some(slot) => {
                *slot = v;
                true
            }
            None => false,
        }
    }

    /// Sets every sample to `v`.
    pub fn fill(&mut self, v: f64) {
        self.data.fill(v);
    }

    /// All `N` samples.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// All `N` samples, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data
    }

    /// The first `n` samples (all `N` if `n > N`).
    pub fn head(&self, n: usize) -> &[f64] {
        &self.data[..n.min(N)]
    }

    /// The first `n` samples, mutable (all `N` if `n > N`).
    pub fn head_mut(&mut self, n: usize) -> &mut [f64] {
        &mut self.data[..n.min(N)]
    }
}
