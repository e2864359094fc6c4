# Image metrics (PSNR, SSIM as scikit-image computes it) and the training losses with analytic
# gradients (L1, 3DGS-style SSIM). Depends only on core: the trainer and the evaluator both use it.
mvgsr_add_library(metrics DEPS mvgsr::core)
