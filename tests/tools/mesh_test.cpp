// mvgsr-mesh end to end on the sample scene: an ideal model (flat Gaussians on the GT mesh) must
// give a mesh on the GT surface; a briefly trained model goes through the real binaries; bad
// input fails cleanly.
#include <doctest/doctest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/core/random.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/recon/geometry_eval.h"
#include "mvgsr/recon/tsdf.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/splat/surface_gaussians.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/mesh_tool.h"
#include "mvgsr/tools/render_eval.h"
#include "mvgsr/tools/robustify.h"
#include "mvgsr/tools/train_tool.h"
#include "test_util.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {

std::string bin(const char* tool) {
  return (test::bin_dir() / tool).string();
}

const tools::ToolContext kQuiet{.tool = "test", .progress_style = ProgressOptions::Style::kSilent};

/// The sample scene imported at 128x96 with an "ideal" model: flat Gaussians sampled on the GT
/// mesh, as a converged PGSR model would be (once per test process).
/// Imports data/sample into `run_dir`.
void import_sample(const fs::path& run_dir, int downscale) {
  tools::ImportOptions o;
  o.input = test::source_dir() / "data" / "sample";
  o.run_dir = run_dir;
  o.downscale = downscale;
  REQUIRE(tools::run_import(o, kQuiet));
}

/// The sample imported at 1/`downscale` into `run`, with `count` opaque Gaussians sampled on
/// its GT mesh as the model of stage "ideal".
void import_with_ideal_model(const fs::path& run, int downscale, std::size_t count) {
  import_sample(run, downscale);
  const auto gt = read_mesh_ply(RunDir(run).scene().gt_mesh_ply()).value();
  const auto model =
      splat::sample_surface_gaussians(gt, {.count = count, .sh_degree = 0, .min_opacity = 0.6f})
          .value();
  REQUIRE(write_gaussian_ply(run / "ideal" / "point_cloud.ply", model));
}

const fs::path& ideal_run() {
  static const test::ScratchDir scratch("mesh_sample-" + std::to_string(::getpid()));
  static const fs::path dir = [] {
    const fs::path d = scratch.path() / "run";
    import_with_ideal_model(d, 2, 60000);
    return d;
  }();
  return dir;
}

std::string read_text(const fs::path& p) {
  return read_file_text(p).value_or("");
}

/// The sample imported at 64x48 into `run` with a small ideal model in stage "ideal", for tests
/// that break the run's files (ideal_run() is shared).
void small_ideal_run(const fs::path& run) {
  import_with_ideal_model(run, 4, 8000);
}

}  // namespace

TEST_CASE("tools/mesh: an ideal model gives a mesh on the ground-truth surface") {
  const fs::path run = ideal_run();
  tools::MeshToolOptions o{
      .run_dir = run, .model_stage = "ideal", .voxel = 0.01, .components = 1, .threads = 2};
  const auto s = tools::run_mesh(o, kQuiet);
  REQUIRE_MESSAGE(s, (s ? "" : s.error().what()));
  MESSAGE("ideal model: " << s->views << " views, " << s->vertices << " vertices, " << s->faces
                          << " faces (" << s->components << " components before filtering), "
                          << s->blocks << " blocks, " << s->volume_bytes / 1e6 << " MB, "
                          << s->seconds << " s (render " << s->render_s << ", fuse " << s->fuse_s
                          << ", extract " << s->extract_s << ")");
  const fs::path out = run / "mesh";
  const auto mesh = read_mesh_ply(out / "mesh.ply").value();
  CHECK(mesh.vertices.size() == s->vertices);
  CHECK(mesh.faces.size() == s->faces);
  CHECK(mesh.colors.size() == mesh.vertices.size());
  CHECK(mesh.normals.size() == mesh.vertices.size());
  CHECK(recon::count_components(mesh) == 1);
  const auto glb = read_mesh_glb(out / "mesh.glb").value();
  CHECK(glb.faces.size() == mesh.faces.size());
  const auto manifest = read_manifest(RunDir(run), "mesh").value();
  CHECK(manifest.stage == "mesh");
  CHECK(manifest.summary["faces"].get<std::size_t>() == s->faces);
  CHECK(manifest.options["sdf_trunc"].get<double>() == doctest::Approx(0.04));
  CHECK(read_text(run / "progress.jsonl").find("\"stage\":\"mesh\"") != std::string::npos);

  // Every vertex close to the GT surface; the GT surface seen by the cameras mostly covered.
  const auto gt = read_mesh_ply(RunDir(run).scene().gt_mesh_ply()).value();
  const auto r =
      recon::evaluate_meshes(mesh, gt, 0.003, {.max_distance = 0.1, .f1_threshold = o.voxel})
          .value();
  MESSAGE("vs GT mesh: accuracy " << r.accuracy << " completeness " << r.completeness
                                  << " precision@" << o.voxel << " " << r.precision << " recall "
                                  << r.recall);
  CHECK(r.accuracy < 0.5 * o.voxel);
  CHECK(r.precision > 0.9);

  // With the object masks the ground plane goes: the objects are separate components.
  o.object_masks = true;
  o.components = 0;
  o.out_stage = "mesh_objects";
  const auto objects = tools::run_mesh(o, kQuiet);
  REQUIRE_MESSAGE(objects, (objects ? "" : objects.error().what()));
  const auto obj_mesh = read_mesh_ply(run / "mesh_objects" / "mesh.ply").value();
  MESSAGE("object masks: " << obj_mesh.faces.size() << " faces, "
                           << recon::count_components(obj_mesh) << " components");
  CHECK(obj_mesh.faces.size() < mesh.faces.size());
  CHECK(recon::count_components(obj_mesh) >= 4);
}

TEST_CASE("tools/mesh: a briefly trained model through mvgsr-train and mvgsr-mesh") {
  test::ScratchDir dir("mesh_cli");
  const fs::path run = dir / "run";
  tools::ImportOptions io;
  io.input = test::source_dir() / "data" / "sample";
  io.run_dir = run;
  io.downscale = 4;
  REQUIRE(tools::run_import(io, kQuiet));
  REQUIRE(test::run_command(bin("mvgsr-train") + " " + run.string() +
                            " -q --iterations 150 --densify.from 30 --densify.every 30 "
                            "--densify.until 150 --loss.normal-from 75 --checkpoint-every 0 "
                            "--snapshot-every 0 -j 2") == 0);
  const std::string mesh_cmd = bin("mvgsr-mesh") + " " + run.string() + " --voxel 0.02 -j 2 ";
  const std::string log = (dir / "log.txt").string();
  REQUIRE(test::run_command(mesh_cmd + "--progress lines > " + log + " 2>&1") == 0);
  const std::string printed = read_text(log);
  CHECK(printed.find("mesh [") != std::string::npos);  // counted progress lines
  const auto summary = printed.find("views fused");
  REQUIRE(summary != std::string::npos);
  MESSAGE(printed.substr(summary));
  const auto mesh = read_mesh_ply(run / "mesh" / "mesh.ply");
  REQUIRE(mesh);
  CHECK(mesh->faces.size() > 100);
  CHECK(fs::exists(run / "mesh" / "mesh.glb"));
  const auto manifest = read_manifest(RunDir(run), "mesh").value();
  CHECK(manifest.tool == "mvgsr-mesh");
  CHECK(manifest.options["voxel"].get<double>() == doctest::Approx(0.02));
  CHECK(manifest.summary["volume_bytes"].get<std::size_t>() > 0);

  // A missing model: exit 1, the message names the file, no folder and no staging leftovers.
  const fs::path missing = dir / "nope" / "model.ply";
  const std::string err = (dir / "err.txt").string();
  CHECK(test::run_command(mesh_cmd + "--stage mesh_bad --model " + missing.string() + " 2> " +
                          err) == 1);
  CHECK(read_text(err).find(missing.string()) != std::string::npos);
  // A truncated model file: named as well.
  const fs::path broken = dir / "broken.ply";
  auto bytes = read_file_bytes(run / "train" / "point_cloud.ply").value();
  bytes.resize(bytes.size() / 3);
  REQUIRE(write_file_atomic(broken, bytes));
  CHECK(test::run_command(mesh_cmd + "--stage mesh_bad --model " + broken.string() + " 2> " +
                          err) == 1);
  CHECK(read_text(err).find("broken.ply") != std::string::npos);
  // Options out of range.
  CHECK(test::run_command(bin("mvgsr-mesh") + " " + run.string() +
                          " --stage mesh_bad --voxel 0 2> " + err) == 1);
  CHECK(read_text(err).find("--voxel") != std::string::npos);
  // A run dir without a scene.
  CHECK(test::run_command(bin("mvgsr-mesh") + " " + (dir / "empty").string() + " 2> " + err) == 1);
  CHECK(read_text(err).find("scene.json") != std::string::npos);
  for (const auto& e : fs::directory_iterator(run))
    CHECK_MESSAGE(e.path().filename().string().rfind("mesh_bad", 0) != 0,
                  "left behind: " << e.path());
  CHECK_FALSE(fs::exists(dir / "empty"));
  // The good mesh from before is untouched.
  CHECK(read_mesh_ply(run / "mesh" / "mesh.ply").value().faces == mesh->faces);
}

TEST_CASE("tools/eval: depth and normal errors against the GT maps of a synthetic scene") {
  // The ideal model lies on the GT surface: small errors; moving it along z makes the depth error
  // grow by about the shift.
  const fs::path run = ideal_run();
  tools::EvalImagesOptions o{.run_dir = run, .model_stage = "ideal", .threads = 2};
  const auto s = tools::run_eval_images(o, kQuiet).value();
  REQUIRE(s.mean_depth_abs_error);
  REQUIRE(s.mean_normal_angle_deg);
  MESSAGE("ideal model: depth error " << *s.mean_depth_abs_error << ", normal error "
                                      << *s.mean_normal_angle_deg << " deg");
  CHECK(*s.mean_depth_abs_error < 0.01);
  CHECK(*s.mean_normal_angle_deg < 15);
  auto model = read_gaussian_ply(run / "ideal" / "point_cloud.ply").value();
  for (std::size_t i = 0; i < model.size(); ++i) model.means[3 * i + 2] += 0.05f;
  REQUIRE(write_gaussian_ply(run / "shifted" / "point_cloud.ply", model));
  o.model_stage = "shifted";
  const auto t = tools::run_eval_images(o, kQuiet).value();
  MESSAGE("shifted by 0.05 in z: depth error " << *t.mean_depth_abs_error);
  CHECK(*t.mean_depth_abs_error > *s.mean_depth_abs_error + 0.01);
  const Json j = Json::parse(read_text(run / "eval" / "images.json"));
  CHECK(j.contains("mean_depth_abs_error"));
  CHECK(j["views"][0].contains("normal_angle_deg"));
  // Synthetic scenes have object masks: PSNR over them is reported too.
  REQUIRE(t.mean_psnr_object);
  CHECK(std::isfinite(*t.mean_psnr_object));
  CHECK(j.contains("mean_psnr_object"));
  CHECK(j["views"][0].contains("psnr_object"));
}

TEST_CASE("tools/eval: training views, and a robustified scene scored against its clean photos") {
  const fs::path run = ideal_run();
  tools::EvalImagesOptions o{.run_dir = run, .model_stage = "ideal", .threads = 2};
  const auto test_views = tools::run_eval_images(o, kQuiet).value();
  o.views = tools::ViewSet::kTrain;
  const auto train_views = tools::run_eval_images(o, kQuiet).value();
  o.views = tools::ViewSet::kAll;
  const auto all_views = tools::run_eval_images(o, kQuiet).value();
  REQUIRE(!test_views.views.empty());
  REQUIRE(!train_views.views.empty());
  CHECK(all_views.views.size() == test_views.views.size() + train_views.views.size());
  // The test views' files are not overwritten by the other sets.
  const Json jt = Json::parse(read_text(run / "eval" / "images.json"));
  CHECK(jt["views_set"] == "test");
  CHECK(jt["views"].size() == test_views.views.size());
  CHECK(Json::parse(read_text(run / "eval" / "images_train.json"))["views"].size() ==
        train_views.views.size());
  CHECK(fs::exists(run / "eval" / "images_all.csv"));

  // A robustified copy: its training photos hold distractors, so scoring them needs the clean
  // originals; against those (--reference) the scores are the clean run's, to the bit.
  const fs::path robust = run.parent_path() / "robust";
  tools::RobustifyOptions ro;
  ro.input_run = run;
  ro.output_run = robust;
  ro.rate = 1.0;
  ro.seed = 3;
  REQUIRE(tools::run_robustify(ro, kQuiet));
  fs::create_directories(robust / "ideal");
  fs::copy_file(run / "ideal" / "point_cloud.ply", robust / "ideal" / "point_cloud.ply",
                fs::copy_options::overwrite_existing);
  tools::EvalImagesOptions r{.run_dir = robust, .model_stage = "ideal", .threads = 2};
  r.views = tools::ViewSet::kTrain;
  const auto refused = tools::run_eval_images(r, kQuiet);
  REQUIRE_FALSE(refused);
  CHECK(refused.error().what().find("distractor_gt") != std::string::npos);
  CHECK(refused.error().what().find("--reference") != std::string::npos);
  r.reference = run;
  const auto against_clean = tools::run_eval_images(r, kQuiet).value();
  REQUIRE(against_clean.views.size() == train_views.views.size());
  for (std::size_t i = 0; i < train_views.views.size(); ++i) {
    CHECK(against_clean.views[i].name == train_views.views[i].name);
    CHECK(against_clean.views[i].psnr == train_views.views[i].psnr);
    CHECK(against_clean.views[i].ssim == train_views.views[i].ssim);
  }
  // Its test views are clean: against its own photos they score as in the clean run.
  r.reference.clear();
  r.views = tools::ViewSet::kTest;
  CHECK(tools::run_eval_images(r, kQuiet).value().mean_psnr == test_views.mean_psnr);
  // A reference without the run's views is refused, naming it.
  const fs::path other = run.parent_path() / "other";
  import_sample(other, 4);
  r.reference = other;
  r.views = tools::ViewSet::kTrain;
  const auto mismatch = tools::run_eval_images(r, kQuiet);
  REQUIRE_FALSE(mismatch);
  CHECK(mismatch.error().what().find("image size") != std::string::npos);
}

TEST_CASE(
    "tools/eval: multi-view depth consistency is high for the ideal model, lower when noisy") {
  const fs::path run = ideal_run();
  tools::EvalConsistencyOptions o{.run_dir = run, .model_stage = "ideal", .threads = 2};
  const auto s = tools::run_eval_consistency(o, kQuiet).value();
  MESSAGE("ideal model: " << s.pairs << " pairs, median " << s.median_error_px << " px, "
                          << 100 * s.within_1px << " % < 1 px");
  CHECK(s.pairs > 0);
  CHECK(s.median_error_px < 0.5);
  CHECK(s.within_1px > 0.7);
  auto model = read_gaussian_ply(run / "ideal" / "point_cloud.ply").value();
  Rng rng(5);
  for (float& m : model.means) m += static_cast<float>(0.03 * rng.normal());
  REQUIRE(write_gaussian_ply(run / "noisy" / "point_cloud.ply", model));
  o.model_stage = "noisy";
  const auto t = tools::run_eval_consistency(o, kQuiet).value();
  MESSAGE("noisy model: median " << t.median_error_px << " px, " << 100 * t.within_1px
                                 << " % < 1 px");
  CHECK(t.median_error_px > s.median_error_px);
  CHECK(t.within_1px < s.within_1px);
  const Json j = Json::parse(read_text(run / "eval" / "consistency.json"));
  CHECK(j["pairs"].get<std::size_t>() == t.pairs);
  o.neighbors = 0;
  CHECK_FALSE(tools::run_eval_consistency(o, kQuiet));
}

TEST_CASE("tools/eval: a photo or object mask of another size than its view is an error") {
  // It named neither file: the image metrics aborted on the size mismatch (images), or the mask
  // was read out of bounds and the run exited 0 (consistency).
  test::ScratchDir dir("eval_sizes");
  const fs::path run = dir / "run";
  small_ideal_run(run);
  const RunDir r(run);
  const Scene scene = tools::load_scene(r).value();
  const View& test_view = scene.view(scene.indices(Split::kTest).front());
  const View& train_view = scene.view(scene.indices(Split::kTrain).front());
  REQUIRE(test_view.has_object_mask);
  REQUIRE(train_view.has_object_mask);
  REQUIRE(test_view.camera.intrinsics.width == 64);
  REQUIRE(test_view.camera.intrinsics.height == 48);
  tools::EvalImagesOptions o{.run_dir = run, .model_stage = "ideal", .threads = 2};
  REQUIRE(tools::run_eval_images(o, kQuiet));
  fs::remove_all(run / "eval");
  const auto expect_error = [](const auto& result, const fs::path& file) {
    REQUIRE_FALSE(result);
    const std::string what = result.error().what();
    INFO(what);
    CHECK(result.error().code() == ErrorCode::kInconsistent);
    CHECK(what.find(file.string()) != std::string::npos);
    CHECK(what.find("16x12") != std::string::npos);
    CHECK(what.find("64x48") != std::string::npos);
  };
  // An object mask of a test view.
  const fs::path mask = r.scene().mask(MaskKind::kObject, test_view.name);
  const auto mask_bytes = read_file_bytes(mask).value();
  REQUIRE(write_mask(mask, ImageU8(16, 12, 1)));
  expect_error(tools::run_eval_images(o, kQuiet), mask);
  REQUIRE(write_file_atomic(mask, mask_bytes));
  // A test photo.
  const fs::path photo = r.scene().image(test_view.name);
  const auto photo_bytes = read_file_bytes(photo).value();
  REQUIRE(write_image(photo, ImageF(16, 12, 3)));
  expect_error(tools::run_eval_images(o, kQuiet), photo);
  REQUIRE(write_file_atomic(photo, photo_bytes));
  // The photo of a --reference run (same cameras: a copy of the run).
  const fs::path ref = dir / "ref";
  fs::create_directories(ref);
  fs::copy(run / "scene", ref / "scene", fs::copy_options::recursive);
  const fs::path ref_photo = RunDir(ref).scene().image(test_view.name);
  REQUIRE(write_image(ref_photo, ImageF(16, 12, 3)));
  o.reference = ref;
  expect_error(tools::run_eval_images(o, kQuiet), ref_photo);
  CHECK_FALSE(fs::exists(run / "eval"));  // nothing written
  o.reference.clear();
  CHECK(tools::run_eval_images(o, kQuiet));
  // A training view's object mask for the consistency check.
  const fs::path train_mask = r.scene().mask(MaskKind::kObject, train_view.name);
  REQUIRE(write_mask(train_mask, ImageU8(16, 12, 1)));
  tools::EvalConsistencyOptions c{.run_dir = run, .model_stage = "ideal", .threads = 2};
  expect_error(tools::run_eval_consistency(c, kQuiet), train_mask);
  CHECK_FALSE(fs::exists(run / "eval" / "consistency.json"));
  c.object_masks = false;  // the masks unused: fine
  CHECK(tools::run_eval_consistency(c, kQuiet));
}

TEST_CASE("tools/render: --out-stage must be a folder of its own in the run dir") {
  // It wrote into scene/, a model's folder (their manifests overwritten) or outside the run.
  test::ScratchDir dir("render_stage");
  const fs::path run = dir / "run";
  small_ideal_run(run);
  fs::create_directories(run / "train");
  fs::copy_file(run / "ideal" / "point_cloud.ply", run / "train" / "point_cloud.ply");
  const std::string scene_manifest = read_text(run / "scene" / "manifest.json");
  for (const std::string& out :
       {std::string("scene"), std::string("ideal"), std::string("train"), std::string(""),
        std::string("."), std::string(".."), std::string("../x"), std::string("sub/dir"),
        (dir / "abs").string()}) {
    INFO(out);
    tools::RenderToolOptions ro{.run_dir = run, .model_stage = "ideal", .out_stage = out};
    const auto r = tools::run_render(ro, kQuiet);
    REQUIRE_FALSE(r);
    CHECK(r.error().code() == ErrorCode::kInvalidArgument);
    CHECK(r.error().what().find("--out-stage") != std::string::npos);
  }
  CHECK(read_text(run / "scene" / "manifest.json") == scene_manifest);
  CHECK_FALSE(fs::exists(run / "scene" / "test"));
  CHECK_FALSE(fs::exists(run / "train" / "manifest.json"));
  CHECK_FALSE(fs::exists(run / "ideal" / "manifest.json"));
  CHECK_FALSE(fs::exists(dir / "x"));
  CHECK_FALSE(fs::exists(dir / "abs"));
  CHECK_FALSE(fs::exists(run / "sub"));
  // The binary says which option and why.
  const std::string err = (dir / "err.txt").string();
  CHECK(test::run_command(bin("mvgsr-render") + " " + run.string() +
                          " --model-stage ideal --out-stage scene 2> " + err) == 1);
  CHECK(read_text(err).find("--out-stage must not be empty or 'scene'") != std::string::npos);
  CHECK(read_text(run / "scene" / "manifest.json") == scene_manifest);
  // A folder of another tool's outputs (its manifest says which) is not replaced: the folder
  // is swapped as a whole, so `--out-stage masks` deleted the masks.
  fs::create_directories(run / "masks");
  Manifest masks;
  masks.stage = "masks";
  masks.tool = "mvgsr-mask";
  REQUIRE(write_manifest(run / "masks", masks));
  REQUIRE(write_file_atomic(run / "masks" / "keep.png", std::string_view("x")));
  tools::RenderToolOptions into_masks{.run_dir = run, .model_stage = "ideal", .out_stage = "masks"};
  const auto m = tools::run_render(into_masks, kQuiet);
  REQUIRE_FALSE(m);
  CHECK(m.error().what().find("names a folder of mvgsr-mask's outputs") != std::string::npos);
  CHECK(fs::exists(run / "masks" / "keep.png"));
  // An empty view set is an error, and the renders already there stay.
  tools::RenderToolOptions all{.run_dir = run, .model_stage = "ideal", .out_stage = "render"};
  REQUIRE(tools::run_render(all, kQuiet));
  const auto frames_before = fs::last_write_time(run / "render" / "test");
  Json scene = read_json(run / "scene" / "scene.json").value();
  for (auto& v : scene["views"]) v["split"] = "train";
  REQUIRE(write_json(run / "scene" / "scene.json", scene));
  const auto none = tools::run_render(all, kQuiet);
  REQUIRE_MESSAGE(!none, (none ? std::to_string(none->frames) + " frames" : ""));
  CHECK(none.error().what().find("no test views to render") != std::string::npos);
  CHECK(fs::last_write_time(run / "render" / "test") == frames_before);
}

TEST_CASE("tools/render: a failed render leaves the previous frames, or no stage folder") {
  // The frames were written straight into the stage: a failure left a partial set behind.
  test::ScratchDir dir("render_staged");
  const fs::path run = dir / "run";
  small_ideal_run(run);
  tools::RenderToolOptions ro{.run_dir = run, .model_stage = "ideal", .threads = 2};
  REQUIRE(tools::run_render(ro, kQuiet));
  ro.views = tools::ViewSet::kTrain;  // another set in the same stage
  REQUIRE(tools::run_render(ro, kQuiet));
  ro.views = tools::ViewSet::kTest;
  const auto listing = [](const fs::path& d) {
    std::map<std::string, std::vector<std::uint8_t>> files;
    for (const auto& e : fs::recursive_directory_iterator(d))
      if (e.is_regular_file())
        files[e.path().lexically_relative(d).string()] = read_file_bytes(e.path()).value();
    return files;
  };
  const auto before = listing(run / "render");
  REQUIRE(before.count("manifest.json"));
  CHECK(Json::parse(read_text(run / "render" / "manifest.json"))["outputs"][0] == "render/train/");
  // The last test view gets a name no file can have: its frames fail after the others were
  // rendered, here with another model (other pixels).
  auto model = read_gaussian_ply(run / "ideal" / "point_cloud.ply").value();
  for (float& m : model.means) m += 0.02f;
  REQUIRE(write_gaussian_ply(run / "moved" / "point_cloud.ply", model));
  Json scene = Json::parse(read_text(RunDir(run).scene().scene_json()));
  std::size_t last_test = 0, tests = 0;
  for (std::size_t i = 0; i < scene["views"].size(); ++i)
    if (scene["views"][i]["split"] == "test") {
      last_test = i;
      ++tests;
    }
  REQUIRE(tests >= 2);
  scene["views"][last_test]["name"] = std::string(300, 'v');
  REQUIRE(write_json(RunDir(run).scene().scene_json(), scene));
  ro.model_stage = "moved";
  const auto failed = tools::run_render(ro, kQuiet);
  REQUIRE_FALSE(failed);
  MESSAGE(failed.error().what());
  CHECK(listing(run / "render") == before);  // no frame replaced, no staging folder left
  // Into a new stage: no folder at all.
  ro.out_stage = "render_new";
  CHECK_FALSE(tools::run_render(ro, kQuiet));
  CHECK_FALSE(fs::exists(run / "render_new"));
}

TEST_CASE("tools/render: the float depth TIFF read back by an independent reader") {
  if (test::run_command("/usr/bin/python3 -c 'import cv2, numpy' >/dev/null 2>&1") != 0) {
    MESSAGE("skipped: /usr/bin/python3 with cv2 and numpy not available");
    return;
  }
  test::ScratchDir dir("render_tiff");
  const fs::path run = dir / "run";
  small_ideal_run(run);
  REQUIRE(test::run_command(bin("mvgsr-render") + " " + run.string() +
                            " -q --model-stage ideal --out-stage render_tiff -j 2") == 0);
  const Scene scene = tools::load_scene(RunDir(run)).value();
  const View& v = scene.view(scene.indices(Split::kTest).front());
  const fs::path tiff = run / "render_tiff" / "test" / (v.name + "_depth.tiff");
  const fs::path raw = dir / "depth.f32";
  const fs::path out = dir / "out.txt";
  REQUIRE(
      test::run_command("/usr/bin/python3 -c \"import cv2, sys; a = cv2.imread(sys.argv[1], "
                        "cv2.IMREAD_UNCHANGED); print(a.dtype, a.shape); a.tofile(sys.argv[2])\" " +
                        tiff.string() + " " + raw.string() + " > " + out.string()) == 0);
  const int w = v.camera.intrinsics.width, h = v.camera.intrinsics.height;
  CHECK(read_text(out) == "float32 (" + std::to_string(h) + ", " + std::to_string(w) + ")\n");
  const auto bytes = read_file_bytes(raw).value();
  REQUIRE(bytes.size() == sizeof(float) * static_cast<std::size_t>(w * h));
  std::vector<float> depth(static_cast<std::size_t>(w * h));
  std::memcpy(depth.data(), bytes.data(), bytes.size());
  // The renderer's own depth of that view, as mvgsr-render draws it.
  const auto model = read_gaussian_ply(run / "ideal" / "point_cloud.ply").value();
  auto raster = splat::make_rasterizer(splat::Backend::kCpu).value();
  splat::ForwardOutput f;
  REQUIRE(raster->forward(model, v.camera, {.sh_degree = model.sh_degree, .threads = 2}, f));
  std::size_t surface = 0;
  float worst = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float d = depth[static_cast<std::size_t>(y * w + x)];
      worst = std::max(worst, std::abs(d - f.depth.at(x, y)));
      surface += d > 0;
    }
  CHECK(worst <= 1e-6f);
  CHECK(surface > static_cast<std::size_t>(w * h) / 10);  // the objects and the ground are there
  // OpenCV cannot encode an empty image: an error naming the file, no temp file left.
  const auto bad = write_float_tiff(dir / "empty" / "d.tiff", ImageF(0, 0, 1));
  REQUIRE_FALSE(bad);
  CHECK(bad.error().what().find((dir / "empty" / "d.tiff").string()) != std::string::npos);
  CHECK(fs::is_empty(dir / "empty"));
}

TEST_CASE("tools/eval: --sh-degree renders and scores below the model's SH degree") {
  // The ideal model (degree 0) lifted to degree 2 with random higher coefficients: at degree 0 it
  // scores exactly as the original; at its own degree the extra colour changes the scores. The
  // lowered degree's scores go beside the model's own (images_sh0.json), not over them.
  const fs::path run = ideal_run();
  const auto ideal = read_gaussian_ply(run / "ideal" / "point_cloud.ply").value();
  GaussianSet lifted = ideal;
  lifted.sh_degree = 2;
  lifted.resize(ideal.size());
  Rng rng(5);
  for (std::size_t i = 0; i < ideal.size(); ++i)
    for (int k = 0; k < lifted.coeffs(); ++k)
      for (int c = 0; c < 3; ++c)
        lifted.sh[(i * lifted.coeffs() + k) * 3 + c] =
            k == 0 ? ideal.sh[i * 3 + c] : 0.3f * static_cast<float>(rng.normal());
  REQUIRE(write_gaussian_ply(run / "lifted" / "point_cloud.ply", lifted));
  tools::EvalImagesOptions o{.run_dir = run, .model_stage = "ideal", .threads = 2};
  const auto base = tools::run_eval_images(o, kQuiet).value();
  o.model_stage = "lifted";
  const auto full = tools::run_eval_images(o, kQuiet).value();
  CHECK(Json::parse(read_text(run / "eval" / "images.json"))["sh_degree"] == 2);
  o.sh_degree = 0;
  const auto dc = tools::run_eval_images(o, kQuiet).value();
  CHECK(dc.mean_psnr == base.mean_psnr);
  CHECK(dc.mean_ssim == base.mean_ssim);
  CHECK(std::abs(full.mean_psnr - base.mean_psnr) > 0.1);
  const Json j0 = Json::parse(read_text(run / "eval" / "images_sh0.json"));
  CHECK(j0["sh_degree"] == 0);
  CHECK(j0["mean_psnr"].get<double>() == dc.mean_psnr);
  CHECK(Json::parse(read_text(run / "eval" / "images.json"))["mean_psnr"].get<double>() ==
        full.mean_psnr);
  // Above the model's degree it renders at the model's (and writes images.json).
  o.sh_degree = 3;
  CHECK(tools::run_eval_images(o, kQuiet).value().mean_psnr == full.mean_psnr);
  o.sh_degree = 4;
  CHECK_FALSE(tools::run_eval_images(o, kQuiet));
  // mvgsr-render at degree 0 draws the original's pixels.
  tools::RenderToolOptions ro{.run_dir = run, .model_stage = "lifted", .out_stage = "render_sh0"};
  ro.sh_degree = 0;
  ro.threads = 2;
  REQUIRE(tools::run_render(ro, kQuiet));
  ro.model_stage = "ideal";
  ro.out_stage = "render_ideal";
  ro.sh_degree = -1;
  REQUIRE(tools::run_render(ro, kQuiet));
  const auto name =
      Json::parse(read_text(run / "eval" / "images.json"))["views"][0]["view"].get<std::string>();
  CHECK(read_text(run / "render_sh0" / "test" / (name + "_rgb.png")) ==
        read_text(run / "render_ideal" / "test" / (name + "_rgb.png")));
  CHECK(Json::parse(read_text(run / "render_sh0" / "manifest.json"))["summary"]["sh_degree"] == 0);
}

namespace {
/// A short training of the 4×-downscaled sample in `run`: `iterations`, densifying every `every`
/// from `every` until `until`, the normal loss from `normal_from`, two threads, no checkpoints or
/// snapshots (each test turns on what it exercises).
tools::TrainToolOptions short_training(const fs::path& run, int iterations, int every, int until,
                                       int normal_from) {
  tools::TrainToolOptions o;
  o.run_dir = run;
  o.train.iterations = iterations;
  o.train.densify_from = every;
  o.train.densify_every = every;
  o.train.densify_until = until;
  o.train.normal_from_iteration = normal_from;
  o.train.threads = 2;
  o.checkpoint_every = 0;
  o.snapshot_every = 0;
  return o;
}
}  // namespace

TEST_CASE("tools/train: --eval-every scores the test views as mvgsr-eval does, model unchanged") {
  test::ScratchDir dir("train_eval_every");
  const fs::path run = dir / "run";
  import_sample(run, 4);
  tools::TrainToolOptions o = short_training(run, 120, 30, 90, 60);
  o.stage = "plain";
  REQUIRE(tools::run_train(o, kQuiet));
  // A stale line from an earlier run of the stage: a fresh run starts the curve anew.
  REQUIRE(write_file_atomic(run / "scored" / "heldout.jsonl",
                            std::string("{\"iteration\": 7, \"psnr\": 1}\n")));
  o.stage = "scored";
  o.eval_every = 50;
  const auto sum = tools::run_train(o, kQuiet).value();
  // Scoring renders with its own rasterizer and touches no state: the same model, bit for bit.
  CHECK(read_file_bytes(run / "scored" / "point_cloud.ply").value() ==
        read_file_bytes(run / "plain" / "point_cloud.ply").value());
  // At 50, 100 and the last iteration; the last equals mvgsr-eval images on the final model.
  std::vector<Json> lines;
  for (std::istringstream in(read_text(run / "scored" / "heldout.jsonl")); !in.eof();) {
    std::string line;
    std::getline(in, line);
    if (!line.empty()) lines.push_back(Json::parse(line));
  }
  REQUIRE(lines.size() == 3);
  CHECK(lines[0]["iteration"] == 50);
  CHECK(lines[1]["iteration"] == 100);
  CHECK(lines[2]["iteration"] == 120);
  const auto eval =
      tools::run_eval_images({.run_dir = run, .model_stage = "scored", .threads = 2}, kQuiet)
          .value();
  CHECK(lines[2]["views"] == eval.views.size());
  CHECK(lines[2]["psnr"].get<double>() == doctest::Approx(eval.mean_psnr).epsilon(1e-12));
  CHECK(lines[2]["ssim"].get<double>() == doctest::Approx(eval.mean_ssim).epsilon(1e-12));
  // Each view's scores, in the order and with the figures of mvgsr-eval's per-view rows.
  REQUIRE(lines[2]["per_view"].size() == eval.views.size());
  for (std::size_t i = 0; i < eval.views.size(); ++i) {
    const Json& pv = lines[2]["per_view"][i];
    CHECK(pv["view"] == eval.views[i].name);
    CHECK(pv["psnr"].get<double>() == doctest::Approx(eval.views[i].psnr).epsilon(1e-12));
    CHECK(pv["ssim"].get<double>() == doctest::Approx(eval.views[i].ssim).epsilon(1e-12));
  }
  CHECK(lines[2]["psnr"].get<double>() > lines[0]["psnr"].get<double>());  // it learns
  CHECK(sum.last_heldout == lines[2]);
  CHECK(read_manifest(RunDir(run), "scored").value().summary["heldout"] == lines[2]);
  // The same scores in progress.jsonl, tagged with the stage.
  const std::string progress = read_text(RunDir(run).progress_jsonl());
  CHECK(progress.find("\"event\":\"heldout\"") != std::string::npos);
  CHECK(progress.find("\"stage\":\"scored\"") != std::string::npos);
  // Each training line's window covers the iterations since the line before: together all 120,
  // and the loop's time per iteration holds the trainer's parts.
  int windowed = 0;
  for (std::istringstream in(progress); !in.eof();) {
    std::string line;
    std::getline(in, line);
    if (line.empty()) continue;
    const Json j = Json::parse(line);
    if (j["stage"] != "scored" || !j.contains("iteration") || j.contains("event")) continue;
    windowed += j["window_iterations"].get<int>();
    CHECK(j["window_iteration_ms"].get<double>() >= j["window_forward_ms"].get<double>() +
                                                        j["window_backward_ms"].get<double>() +
                                                        j["window_update_ms"].get<double>());
    CHECK(j.contains("update_ms"));
  }
  CHECK(windowed == 120);
  // A negative interval is refused.
  o.eval_every = -1;
  CHECK_FALSE(tools::run_train(o, kQuiet));
}

TEST_CASE("tools/train: --eval-every scores before an opacity reset, not the transparent model") {
  test::ScratchDir dir("train_eval_reset");
  const fs::path run = dir / "run";
  import_sample(run, 4);
  tools::TrainToolOptions o = short_training(run, 50, 10, 40, 20);
  o.train.opacity_reset_every = 30;  // the reset ends iteration 30; none at 60 or in the last 10
  o.eval_every = 30;
  o.stage = "scored";
  CHECK(train::resets_opacity_at(o.train, 30));
  CHECK_FALSE(train::resets_opacity_at(o.train, 29));
  CHECK_FALSE(train::resets_opacity_at(o.train, 45));  // final stretch
  o.train.opacity_reset_every = 20;
  CHECK_FALSE(train::resets_opacity_at(o.train, 40));  // not before densify_until
  o.train.opacity_reset_every = 30;
  REQUIRE(tools::run_train(o, kQuiet));
  const auto read_lines = [&](const char* stage) {
    std::vector<Json> lines;
    for (std::istringstream in(read_text(run / stage / "heldout.jsonl")); !in.eof();) {
      std::string line;
      std::getline(in, line);
      if (!line.empty()) lines.push_back(Json::parse(line));
    }
    return lines;
  };
  const auto lines = read_lines("scored");
  REQUIRE(lines.size() == 2);
  CHECK(lines[0]["iteration"] == 29);
  CHECK(lines[1]["iteration"] == 50);
  // Scoring every iteration: 29 is scored after its step, 30 (the transparent model) not at all.
  // The score taken before step 30 above is that same model's.
  o.eval_every = 1;
  o.stage = "every";
  REQUIRE(tools::run_train(o, kQuiet));
  const auto every = read_lines("every");
  REQUIRE(every.size() == 49);
  CHECK(every[28]["iteration"] == 29);
  CHECK(every[29]["iteration"] == 31);
  CHECK(every[28] == lines[0]);
  CHECK(every.back() == lines[1]);
  // A run that dies after its pre-reset score: checkpoint 29 is written after step 29 and the
  // score filed under 29 is taken before step 30. A crash at 40 (latest.ply cannot be written:
  // a folder is in its way) leaves both; the resumed run starts at 29 and must not file 29 again.
  o.eval_every = 30;
  o.checkpoint_every = 29;
  o.snapshot_every = 40;
  o.stage = "crashed";
  fs::create_directories(run / "crashed" / "latest.ply" / "blocker");
  CHECK_FALSE(tools::run_train(o, kQuiet));
  REQUIRE(fs::exists(run / "crashed" / "checkpoints" / "ckpt_000029.bin"));
  REQUIRE(read_lines("crashed").size() == 1);
  fs::remove_all(run / "crashed" / "latest.ply");
  o.resume = true;
  const auto resumed = tools::run_train(o, kQuiet);
  REQUIRE_MESSAGE(resumed, resumed.error().what());
  CHECK(resumed->resumed_from == 29);
  const auto after = read_lines("crashed");
  REQUIRE(after.size() == 2);
  CHECK(after[0] == lines[0]);
  CHECK(after[1] == lines[1]);  // and the resumed training is the uninterrupted one
}

TEST_CASE("tools/train: --checkpoint-minutes checkpoints by time, and the resume is exact") {
  test::ScratchDir dir("train_ckpt_minutes");
  const fs::path run = dir / "run";
  import_sample(run, 4);
  tools::TrainToolOptions o = short_training(run, 60, 10, 50, 20);
  o.stage = "straight";
  REQUIRE(tools::run_train(o, kQuiet));
  // Every iteration is "15 minutes after the last checkpoint" at this setting; a crash at 40
  // (latest.ply cannot be written: a folder is in its way) leaves the two newest: 38 and 39.
  o.checkpoint_minutes = 1e-9;
  o.snapshot_every = 40;
  o.stage = "timed";
  fs::create_directories(run / "timed" / "latest.ply" / "blocker");
  CHECK_FALSE(tools::run_train(o, kQuiet));
  const fs::path ckpts = run / "timed" / "checkpoints";
  CHECK(fs::exists(ckpts / "ckpt_000038.bin"));
  CHECK(fs::exists(ckpts / "ckpt_000039.bin"));
  CHECK_FALSE(fs::exists(ckpts / "ckpt_000037.bin"));
  fs::remove_all(run / "timed" / "latest.ply");
  o.resume = true;
  const auto resumed = tools::run_train(o, kQuiet);
  REQUIRE_MESSAGE(resumed, resumed.error().what());
  CHECK(resumed->resumed_from == 39);
  CHECK(read_file_bytes(run / "timed" / "point_cloud.ply").value() ==
        read_file_bytes(run / "straight" / "point_cloud.ply").value());
  // Neither by count nor by time: no checkpoint at all.
  o.checkpoint_minutes = 0;
  o.snapshot_every = 40;
  o.resume = false;
  o.stage = "none";
  fs::create_directories(run / "none" / "latest.ply" / "blocker");
  CHECK_FALSE(tools::run_train(o, kQuiet));
  CHECK(fs::is_empty(run / "none" / "checkpoints"));
  o.checkpoint_minutes = -1;
  CHECK_FALSE(tools::run_train(o, kQuiet));
}
