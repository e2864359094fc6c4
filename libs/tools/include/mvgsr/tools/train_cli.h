#pragma once
/// The training options that mvgsr-train and `mvgsr run` (for its final training) share: one
/// registration, so both commands take the same names, defaults and help texts, and a flag
/// measured with mvgsr-train can be passed to the whole pipeline unchanged.

#include <CLI/CLI.hpp>
#include <string>
#include <utility>
#include <vector>

#include "mvgsr/tools/train_tool.h"

namespace mvgsr::tools {

/// Registers the training hyperparameters of `o` on `app` (an app, subcommand or option group):
/// losses, learning rates, SH, L_mv, densification, MV-Prune, the trims and the weight prune,
/// initialisation, exposure, Adam's mode, the spatial sort, the masks' dilation and SSIM fill.
/// Not the run control (stage, iterations, seed, which masks, checkpoints, logging, threads):
/// each command registers those itself, as their meaning differs between them.
///
/// CLI11 keeps references to the bound variables: `o` and this object must outlive the parse,
/// so it is neither copied nor moved.
class TrainingFlags {
 public:
  TrainingFlags(CLI::App& app, TrainToolOptions& o);
  TrainingFlags(const TrainingFlags&) = delete;
  TrainingFlags& operator=(const TrainingFlags&) = delete;
  TrainingFlags(TrainingFlags&&) = delete;
  TrainingFlags& operator=(TrainingFlags&&) = delete;
  ~TrainingFlags() = default;

  /// After the parse: the options kept as strings (MV-Prune's policy) into `t`.
  void apply(train::TrainOptions& t) const;

  /// `scale_schedule(t, iterations)` (pipeline.h), except for the schedule points that the
  /// command line set: those keep the given iteration.
  void scale_schedule_keeping_given(train::TrainOptions& t, int iterations) const;

 private:
  std::string mv_prune_;
  /// The options of the iterations that scale_schedule moves, with the member each binds.
  std::vector<std::pair<const CLI::Option*, int train::TrainOptions::*>> schedule_;
};

}  // namespace mvgsr::tools
