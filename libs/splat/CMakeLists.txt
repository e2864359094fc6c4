# Differentiable Gaussian rasterizer (CPU backend), reference renderer, surface sampling.
mvgsr_add_library(splat DEPS mvgsr::geometry)
# Keep a·b + c as two roundings unless written as an explicit FMA, so the portable SIMD path and
# the per-Gaussian code compute the same bits wherever they are inlined (forward and backward must
# agree on every skip/stop decision).
target_compile_options(mvgsr_splat PRIVATE -ffp-contract=off)
