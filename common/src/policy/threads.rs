//! The threads that do the learner's arithmetic, with denormals flushed to zero.
//!
//! ELU's tail (`exp(x) - 1` for very negative `x`) and small gradients make denormal floats,
//! which the FPU handles in microcode: candle 0.11 out of the box spent 90% of an update there
//! (5.9 s instead of 1.06 s). Flush-to-zero and denormals-are-zero are per-thread MXCSR bits, so
//! they are set on the calling thread and on every worker when it starts.

use super::PolicyError;

/// Sets flush-to-zero and denormals-are-zero on the current thread (a no-op off x86-64).
pub fn flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    {
        const FTZ: u32 = 1 << 15;
        const DAZ: u32 = 1 << 6;
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr read and write this thread's SSE control register only; the
        // bits set change how subnormal results are rounded, nothing about memory.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &raw mut csr, options(nostack));
            csr |= FTZ | DAZ;
            std::arch::asm!("ldmxcsr [{}]", in(reg) &raw const csr, options(nostack, readonly));
        }
    }
}

/// A rayon pool of `threads` workers (0: one per core) whose threads flush denormals.
///
/// Run the update inside `pool.install(..)`: the matrix products (gemm) and the per-network
/// fork/join then use these workers.
pub fn math_pool(threads: usize) -> Result<rayon::ThreadPool, PolicyError> {
    flush_denormals();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("learner-math-{i}"))
        .start_handler(|_| flush_denormals())
        .build()
        .map_err(|e| PolicyError::ThreadPool(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn denormals_flush_on_pool_threads() {
        let pool = math_pool(1).unwrap();
        let tiny = pool.install(|| std::hint::black_box(f32::MIN_POSITIVE) * std::hint::black_box(0.5));
        assert_eq!(tiny, 0.0);
    }
}
