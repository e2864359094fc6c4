#include "window.h"

// gl.h first: it defines GL_GLEXT_PROTOTYPES and includes the core profile header, so GLFW must
// not include its own GL header.
#include "mvgsr/view/gl.h"
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <deque>
#include <map>
#include <optional>

#include "mvgsr/core/log.h"
#include "mvgsr/core/run_dir.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/view/session.h"

namespace mvgsr::view {

namespace fs = std::filesystem;

namespace {
using Clock = std::chrono::steady_clock;

/// GLFW's process-wide state as a scoped value (one per run_window).
class GlfwLibrary {
 public:
  static Result<GlfwLibrary> init() {
    if (!glfwInit())
      return fail(ErrorCode::kUnsupported,
                  "cannot initialise GLFW (no display? run under xvfb-run -a, or use --headless)");
    return GlfwLibrary();
  }
  GlfwLibrary(GlfwLibrary&& o) noexcept : live_(std::exchange(o.live_, false)) {}
  GlfwLibrary& operator=(GlfwLibrary&&) = delete;
  ~GlfwLibrary() {
    if (live_) glfwTerminate();
  }

 private:
  GlfwLibrary() = default;
  bool live_ = true;
};

struct WindowDeleter {
  void operator()(GLFWwindow* w) const { glfwDestroyWindow(w); }
};
using WindowPtr = std::unique_ptr<GLFWwindow, WindowDeleter>;

/// Dear ImGui context and its GLFW/OpenGL3 backends, shut down in reverse order.
class ImGuiScope {
 public:
  explicit ImGuiScope(GLFWwindow* window) {
    IMGUI_CHECKVERSION();
    ImGui::CreateContext();
    ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini next to the user's files
    ImGui::StyleColorsDark();
    ImGui_ImplGlfw_InitForOpenGL(window, true);
    ImGui_ImplOpenGL3_Init("#version 450");
  }
  ImGuiScope(const ImGuiScope&) = delete;
  ImGuiScope& operator=(const ImGuiScope&) = delete;
  ~ImGuiScope() {
    ImGui_ImplOpenGL3_Shutdown();
    ImGui_ImplGlfw_Shutdown();
    ImGui::DestroyContext();
  }
};

/// An RGBA8 texture of an image for ImGui::Image.
struct ImageTexture {
  Texture texture;
  int width = 0, height = 0;
};

ImageTexture upload_rgb(const ImageF& rgb, const ImageU8* overlay = nullptr) {
  ImageTexture t;
  t.width = rgb.width();
  t.height = rgb.height();
  std::vector<std::uint8_t> px(rgb.pixel_count() * 4);
  for (int y = 0; y < rgb.height(); ++y)
    for (int x = 0; x < rgb.width(); ++x) {
      const std::size_t o = (static_cast<std::size_t>(y) * rgb.width() + x) * 4;
      const bool m = overlay && overlay->width() == rgb.width() &&
                     overlay->height() == rgb.height() && overlay->at(x, y) > 127;
      for (int c = 0; c < 3; ++c) {
        float v = std::clamp(rgb.at(x, y, c), 0.f, 1.f);
        if (m) v = 0.45f * v + 0.55f * (c == 0 ? 1.f : 0.1f);
        px[o + c] = static_cast<std::uint8_t>(std::lround(255.f * v));
      }
      px[o + 3] = 255;
    }
  t.texture = make_texture(t.width, t.height, GL_RGBA8);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage2D(t.texture.id(), 0, 0, 0, t.width, t.height, GL_RGBA, GL_UNSIGNED_BYTE,
                      px.data());
  return t;
}

/// The photo and masks of one training view.
struct ViewPanel {
  int index = -1;
  std::string name;
  ImageTexture photo;
  std::vector<std::pair<std::string, ImageTexture>> masks;  // label, photo with mask overlay
};

ViewPanel load_view_panel(const ViewerSession& s, int index) {
  ViewPanel p;
  p.index = index;
  const View& v = s.train_views()[static_cast<std::size_t>(index)];
  p.name = v.name;
  if (!s.target().run) return p;
  const RunDir run(*s.target().run);
  const SceneLayout scene = run.scene();
  auto img = read_image(scene.image(v.name));
  if (!img) {
    log::warn("{}", img.error().what());
    return p;
  }
  p.photo = upload_rgb(img->rgb);
  const std::array<std::pair<const char*, fs::path>, 4> masks = {{
      {"distractor GT", scene.mask(MaskKind::kDistractorGt, v.name)},
      {"ignore", scene.mask(MaskKind::kIgnoreUser, v.name)},
      {"Mask_mv", run.root() / "masks" / "mv" / (v.name + ".png")},
      {"Mask_sam", run.root() / "masks" / "sam" / (v.name + ".png")},
  }};
  for (const auto& [label, path] : masks) {
    std::error_code ec;
    if (!fs::exists(path, ec)) continue;
    auto m = read_mask(path);
    if (m) p.masks.emplace_back(label, upload_rgb(img->rgb, &*m));
  }
  return p;
}

void image_fit(const ImageTexture& t, float max_w) {
  if (!t.texture) return;
  const float w = std::min(max_w, static_cast<float>(t.width));
  const float h = w * static_cast<float>(t.height) / static_cast<float>(std::max(t.width, 1));
  ImGui::Image(reinterpret_cast<ImTextureID>(static_cast<std::uintptr_t>(t.texture.id())),
               ImVec2(w, h));
}

void plot(const char* label, const std::vector<float>& v) {
  if (v.empty()) {
    ImGui::TextDisabled("%s: no data yet", label);
    return;
  }
  const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
  const std::string overlay = fmt::format("{:.4g} (min {:.4g}, max {:.4g})", v.back(), *lo, *hi);
  ImGui::PlotLines(label, v.data(), static_cast<int>(v.size()), 0, overlay.c_str(), *lo, *hi,
                   ImVec2(0, 70));
}

struct MouseState {
  bool left = false, right = false, middle = false;
  double press_x = 0, press_y = 0, last_x = 0, last_y = 0;
  bool moved = false;
};

/// Training camera `c` fitted into a (w, h) framebuffer without changing its pose, principal point
/// or aspect: uniformly scaled and centred (letterboxed), so the render lines up with the photo.
Camera fit_camera(const Camera& c, int w, int h) {
  const auto& k = c.intrinsics;
  const double s = std::min(static_cast<double>(w) / k.width, static_cast<double>(h) / k.height);
  Camera out = c;
  out.intrinsics = {w,
                    h,
                    k.fx * s,
                    k.fy * s,
                    k.cx * s + 0.5 * (w - k.width * s),
                    k.cy * s + 0.5 * (h - k.height * s)};
  return out;
}

constexpr std::array<const char*, kRenderModeCount> kModeLabels = {"RGB",
                                                                   "Depth",
                                                                   "Normal",
                                                                   "Opacity",
                                                                   "Gaussian size",
                                                                   "Multi-view contribution",
                                                                   "Floaters (near cameras)"};
}  // namespace

Result<void> run_window(const WindowOptions& o) {
  ViewerSession session = MVGSR_TRY(ViewerSession::open(o.target, o.scene_run));
  GlfwLibrary glfw = MVGSR_TRY(GlfwLibrary::init());
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  const std::string title = "mvgsr-view — " + session.model_path().string();
  WindowPtr window(glfwCreateWindow(o.width, o.height, title.c_str(), nullptr, nullptr));
  if (!window)
    return fail(ErrorCode::kUnsupported,
                "cannot create an OpenGL 4.5 core window (use --headless for EGL rendering)");
  glfwMakeContextCurrent(window.get());
  glfwSwapInterval(0);

  SceneRenderer renderer = MVGSR_TRY(SceneRenderer::create());
  ImGuiScope imgui(window.get());
  renderer.set_model(session.model());
  if (session.mesh()) renderer.set_mesh(*session.mesh());

  ViewCamera cam = session.default_camera();
  if (o.view >= 0) {
    const Camera c = MVGSR_TRY(session.train_camera(o.view));
    cam.set_from(c, session.scene_scale());
  }
  // The training view the camera is locked to (exact intrinsics) until the user moves it.
  std::optional<int> locked = o.view >= 0 ? std::optional<int>(o.view) : std::nullopt;
  FrameSettings fs;
  fs.mode.mode = MVGSR_TRY(parse_render_mode(o.mode));
  fs.cpu_threads = o.threads;
  std::tie(fs.mode.size_lo, fs.mode.size_hi) = size_range(*session.model());
  int path_choice = o.path == "gl" ? 1 : o.path == "cpu" ? 2 : 0;  // 0 auto
  std::optional<PathChoice> measured;
  bool show_cameras = !session.train_cameras().empty();
  bool fly = false;
  float floater_radius = static_cast<float>(0.15 * session.scene_scale());
  bool crop_on = false;
  auto [crop_lo, crop_hi] = session.bounds();
  std::size_t selected = 0;
  std::array<char, 512> save_path{};
  {
    const std::string def = (session.model_path().parent_path() / "edited.ply").string();
    std::copy_n(def.begin(), std::min(def.size(), save_path.size() - 1), save_path.begin());
  }
  std::string status;
  std::optional<ViewPanel> panel;
  int highlight = o.view;
  bool tags_dirty = true, lines_dirty = true;
  ProgressReader progress(session.target().run ? *session.target().run / "progress.jsonl"
                                               : fs::path());
  std::string stage;
  int reloads = 0;
  auto last_poll = Clock::now() - std::chrono::seconds(10);
  std::deque<double> frame_ms;
  MouseState mouse;
  FrameStats last{};
  std::optional<RenderTarget> target;
  auto prev = Clock::now();

  // After a reload or an undo: the crop selection and the size range refer to the new model.
  const auto refresh_model_state = [&] {
    std::tie(fs.mode.size_lo, fs.mode.size_hi) = size_range(*session.model());
    selected = crop_on ? session.select_box(crop_lo, crop_hi) : 0;
    tags_dirty = true;
  };
  const auto refresh_mode_tags = [&]() -> Result<void> {
    if (fs.mode.mode == RenderMode::kContribution && !session.has_contribution() &&
        !session.train_cameras().empty()) {
      const auto t0 = Clock::now();
      MVGSR_TRY_VOID(session.compute_contribution(0.5f, o.threads));
      status = fmt::format("contribution counted over {} training views in {:.1f} s",
                           session.train_cameras().size(),
                           std::chrono::duration<double>(Clock::now() - t0).count());
      tags_dirty = true;
    }
    if (fs.mode.mode == RenderMode::kFloaters) {
      session.tag_near(floater_radius);
      tags_dirty = true;
    }
    return ok();
  };
  MVGSR_TRY_VOID(refresh_mode_tags());

  for (int frame = 0; !glfwWindowShouldClose(window.get()); ++frame) {
    glfwPollEvents();
    const auto now = Clock::now();
    const double dt = std::chrono::duration<double>(now - prev).count();
    prev = now;
    ImGuiIO& io = ImGui::GetIO();

    // Watch mode: files are the interface to the trainer.
    if (o.watch && now - last_poll > std::chrono::milliseconds(500)) {
      last_poll = now;
      if (MVGSR_TRY(session.reload_if_changed())) {
        renderer.set_model(session.model());
        ++reloads;
        refresh_model_state();
        MVGSR_TRY_VOID(refresh_mode_tags());
      }
      progress.poll();
      if (session.target().run) stage = pipeline_stage(*session.target().run);
    }

    // Camera input, only when ImGui does not want the mouse / keyboard.
    double mx = 0, my = 0;
    glfwGetCursorPos(window.get(), &mx, &my);
    int win_w = 0, win_h = 0, fb_w = 0, fb_h = 0;
    glfwGetWindowSize(window.get(), &win_w, &win_h);
    glfwGetFramebufferSize(window.get(), &fb_w, &fb_h);
    if (fb_w <= 0 || fb_h <= 0) {  // minimised: sleep until something happens
      glfwWaitEvents();
      continue;
    }
    const double px_scale = static_cast<double>(fb_w) / std::max(win_w, 1);
    const auto current_camera = [&] {
      return locked ? fit_camera(session.train_cameras()[static_cast<std::size_t>(*locked)], fb_w,
                                 fb_h)
                    : cam.camera(fb_w, fb_h);
    };
    const Camera view_cam = current_camera();
    if (!io.WantCaptureMouse) {
      const bool l = glfwGetMouseButton(window.get(), GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
      const bool r = glfwGetMouseButton(window.get(), GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS;
      const bool m = glfwGetMouseButton(window.get(), GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
      if ((l && !mouse.left) || (r && !mouse.right) || (m && !mouse.middle)) {
        mouse.press_x = mouse.last_x = mx;
        mouse.press_y = mouse.last_y = my;
        mouse.moved = false;
      }
      const double dx = mx - mouse.last_x, dy = my - mouse.last_y;
      if (std::hypot(mx - mouse.press_x, my - mouse.press_y) > 3) mouse.moved = true;
      if (((l && mouse.left) || (r && mouse.right) || (m && mouse.middle)) && (dx != 0 || dy != 0))
        locked.reset();  // the user moves the camera: leave the exact training view
      if (io.MouseWheel != 0) locked.reset();
      if (l && mouse.left) {
        if (fly)
          cam.look(0.005 * dx, 0.005 * dy);
        else
          cam.orbit(-0.005 * dx, 0.005 * dy);
      }
      if ((r && mouse.right) || (m && mouse.middle))
        cam.pan(dx / std::max(win_h, 1), dy / std::max(win_h, 1));
      if (!l && mouse.left && !mouse.moved && !session.train_cameras().empty()) {
        // A click (no drag): jump to the training camera under the cursor.
        if (const auto hit = pick_camera(view_cam, session.train_cameras(), mx * px_scale,
                                         my * px_scale, 20 * px_scale)) {
          cam.set_from(session.train_cameras()[static_cast<std::size_t>(*hit)],
                       session.scene_scale());
          highlight = *hit;
          locked = *hit;
          panel = load_view_panel(session, *hit);
          lines_dirty = true;
        }
      }
      if (io.MouseWheel != 0) cam.zoom(std::pow(0.9, io.MouseWheel));
      mouse.left = l;
      mouse.right = r;
      mouse.middle = m;
      mouse.last_x = mx;
      mouse.last_y = my;
    } else {
      mouse.left = mouse.right = mouse.middle = false;
    }
    if (!io.WantCaptureKeyboard) {
      const auto key = [&](int k) { return glfwGetKey(window.get(), k) == GLFW_PRESS; };
      const double speed = 0.5 * session.scene_scale() * dt * (key(GLFW_KEY_LEFT_SHIFT) ? 4 : 1);
      if (key(GLFW_KEY_W) || key(GLFW_KEY_S) || key(GLFW_KEY_A) || key(GLFW_KEY_D) ||
          key(GLFW_KEY_Q) || key(GLFW_KEY_E))
        locked.reset();
      if (fly || key(GLFW_KEY_W) || key(GLFW_KEY_S) || key(GLFW_KEY_A) || key(GLFW_KEY_D))
        cam.fly(speed * (key(GLFW_KEY_W) - key(GLFW_KEY_S)),
                speed * (key(GLFW_KEY_D) - key(GLFW_KEY_A)),
                speed * (key(GLFW_KEY_E) - key(GLFW_KEY_Q)));
      for (int k = 0; k < kRenderModeCount; ++k)
        if (key(GLFW_KEY_1 + k) && fs.mode.mode != static_cast<RenderMode>(k)) {
          fs.mode.mode = static_cast<RenderMode>(k);
          MVGSR_TRY_VOID(refresh_mode_tags());
        }
    }

    // The frame.
    const Camera frame_cam = current_camera();
    if (fs.mode.mode == RenderMode::kDepth)
      std::tie(fs.mode.depth_near, fs.mode.depth_far) = depth_range(*session.model(), frame_cam);
    if (tags_dirty) {
      renderer.set_tags(session.tags());
      tags_dirty = false;
    }
    if (lines_dirty) {
      std::vector<LineVertex> lines;
      if (show_cameras)
        lines = frustum_lines(session.train_cameras(),
                              static_cast<float>(0.08 * session.scene_scale()), highlight);
      if (crop_on) append_box_lines(crop_lo, crop_hi, {1.f, 0.55f, 0.1f}, lines);
      renderer.set_lines(lines);
      lines_dirty = false;
    }
    // Splats blend into a float target (as headless and the CPU rasterizer do), then the frame
    // is blitted to the window's 8-bit back buffer and the UI drawn over it.
    if (!target || target->width() != fb_w || target->height() != fb_h)
      target = MVGSR_TRY(RenderTarget::create(fb_w, fb_h));
    if (path_choice == 0 && (!measured || frame == 1)) {
      target->bind();
      measured = MVGSR_TRY(choose_path(renderer, frame_cam, fs));
      status = fmt::format("auto path: gl {:.1f} ms, cpu {:.1f} ms -> {}", measured->gl_ms,
                           measured->cpu_ms, to_string(measured->path));
    }
    fs.path = path_choice == 1   ? RenderPath::kGl
              : path_choice == 2 ? RenderPath::kCpu
                                 : measured->path;
    target->bind();
    last = MVGSR_TRY(renderer.render(frame_cam, fs));
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glViewport(0, 0, fb_w, fb_h);
    glBlitNamedFramebuffer(target->framebuffer(), 0, 0, 0, fb_w, fb_h, 0, 0, fb_w, fb_h,
                           GL_COLOR_BUFFER_BIT, GL_NEAREST);
    frame_ms.push_back(1000.0 * dt);
    if (frame_ms.size() > 60) frame_ms.pop_front();

    // The UI.
    ImGui_ImplOpenGL3_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
    ImGui::SetNextWindowSize(ImVec2(430, 0), ImGuiCond_FirstUseEver);
    ImGui::Begin("mvgsr-view");
    double mean_ms = 0;
    for (double v : frame_ms) mean_ms += v / static_cast<double>(frame_ms.size());
    ImGui::Text("%.1f fps (%.1f ms/frame, render %.1f ms)", 1000.0 / std::max(mean_ms, 1e-3),
                mean_ms, last.total_ms);
    ImGui::Text("%zu Gaussians, %zu drawn, %dx%d, %s path", session.model()->size(), last.drawn,
                fb_w, fb_h, std::string(to_string(fs.path)).c_str());
    ImGui::TextWrapped("%s", session.model_path().string().c_str());
    if (locked) ImGui::Text("camera: training view %d (exact; drag to leave)", *locked);
    if (!status.empty()) ImGui::TextWrapped("%s", status.c_str());
    ImGui::Separator();
    const char* paths[] = {"auto (faster)", "GL splats", "CPU rasterizer"};
    if (ImGui::Combo("path", &path_choice, paths, 3)) measured.reset();
    int mode = static_cast<int>(fs.mode.mode);
    if (ImGui::Combo("mode", &mode, kModeLabels.data(), kRenderModeCount)) {
      fs.mode.mode = static_cast<RenderMode>(mode);
      MVGSR_TRY_VOID(refresh_mode_tags());
    }
    if (fs.mode.mode == RenderMode::kContribution) {
      ImGui::SliderFloat("views cap", &fs.mode.contribution_cap, 1.f,
                         std::max(2.f, static_cast<float>(session.train_cameras().size())));
      ImGui::TextWrapped("red: seen (T*alpha > 0.5) in few training views; blue: many");
    }
    if (fs.mode.mode == RenderMode::kFloaters &&
        ImGui::SliderFloat("radius", &floater_radius, 0.f,
                           static_cast<float>(session.scene_scale()))) {
      session.tag_near(floater_radius);
      tags_dirty = true;
    }
    int sh = fs.sh_degree < 0 ? session.model()->sh_degree : fs.sh_degree;
    if (ImGui::SliderInt("SH degree", &sh, 0, session.model()->sh_degree)) fs.sh_degree = sh;
    ImGui::ColorEdit3("background", fs.background.data());
    if (ImGui::Checkbox("cameras", &show_cameras)) lines_dirty = true;
    ImGui::SameLine();
    if (session.mesh()) {
      ImGui::Checkbox("mesh", &fs.show_mesh);
      ImGui::SameLine();
      ImGui::Checkbox("colours", &fs.mesh_vertex_colours);
      ImGui::SameLine();
    }
    ImGui::Checkbox("splats", &fs.show_splats);
    ImGui::SameLine();
    ImGui::Checkbox("fly (WASD/QE)", &fly);
    if (ImGui::Button("reset camera")) cam = session.default_camera(), locked.reset();
    if (!session.train_cameras().empty()) {
      ImGui::SameLine();
      int v = std::max(highlight, 0);
      if (ImGui::InputInt("view", &v) || ImGui::IsItemDeactivatedAfterEdit()) {
        v = std::clamp(v, 0, static_cast<int>(session.train_cameras().size()) - 1);
        highlight = v;
        locked = v;
        cam.set_from(session.train_cameras()[static_cast<std::size_t>(v)], session.scene_scale());
        panel = load_view_panel(session, v);
        lines_dirty = true;
      }
    }
    if (ImGui::CollapsingHeader("Crop box / delete", ImGuiTreeNodeFlags_DefaultOpen)) {
      bool changed = ImGui::Checkbox("crop box", &crop_on);
      const float step = static_cast<float>(0.002 * session.scene_scale());
      changed |= ImGui::DragFloat3("min", crop_lo.data(), step);
      changed |= ImGui::DragFloat3("max", crop_hi.data(), step);
      if (changed) {
        if (crop_on)
          selected = session.select_box(crop_lo, crop_hi);
        else
          clear_selection(session.tags()), selected = 0;
        tags_dirty = lines_dirty = true;
      }
      ImGui::Text("%zu selected", selected);
      if (ImGui::Button("delete inside") && crop_on) {
        status = fmt::format("deleted {} Gaussians", session.delete_selection(true));
        renderer.set_model(session.model()), tags_dirty = true, selected = 0;
      }
      ImGui::SameLine();
      if (ImGui::Button("delete outside") && crop_on) {
        status = fmt::format("deleted {} Gaussians", session.delete_selection(false));
        renderer.set_model(session.model()), tags_dirty = true, selected = 0;
      }
      ImGui::SameLine();
      if (ImGui::Button("undo") && session.undo()) {
        renderer.set_model(session.model());
        refresh_model_state();
        MVGSR_TRY_VOID(refresh_mode_tags());
      }
      ImGui::InputText("##save", save_path.data(), save_path.size());
      ImGui::SameLine();
      if (ImGui::Button("save .ply")) {
        const auto r = session.save(fs::path(save_path.data()));
        status =
            r ? fmt::format("saved {} Gaussians to {}", session.model()->size(), save_path.data())
              : r.error().what();
      }
    }
    if (o.watch && ImGui::CollapsingHeader("Watch", ImGuiTreeNodeFlags_DefaultOpen)) {
      const ProgressCurves& pc = progress.curves();
      ImGui::Text("stage: %s  %lld/%lld  %.1f it/s", (stage.empty() ? pc.stage : stage).c_str(),
                  pc.done, pc.total, pc.it_per_s);
      ImGui::Text("model reloads: %d", reloads);
      plot("loss", pc.loss);
      plot("PSNR", pc.psnr);
      plot("Gaussians", pc.gaussians);
    }
    ImGui::End();
    if (panel) {
      bool open = true;
      ImGui::SetNextWindowPos(ImVec2(static_cast<float>(win_w) - 340.f, 8), ImGuiCond_FirstUseEver);
      ImGui::SetNextWindowSize(ImVec2(330, 0), ImGuiCond_FirstUseEver);
      ImGui::Begin("training view", &open);
      ImGui::Text("view %d: %s", panel->index, panel->name.c_str());
      const float w = ImGui::GetContentRegionAvail().x;
      image_fit(panel->photo, w);
      for (const auto& [label, tex] : panel->masks) {
        ImGui::TextUnformatted(label.c_str());
        image_fit(tex, w);
      }
      ImGui::End();
      if (!open) panel.reset();
    }
    ImGui::Render();
    ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
    MVGSR_TRY_VOID(check_gl("drawing the UI"));

    if (o.frames > 0 && frame + 1 >= o.frames) {
      if (!o.screenshot.empty()) {
        glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
        glReadBuffer(GL_BACK);
        MVGSR_TRY_VOID(write_image(o.screenshot, read_framebuffer(fb_w, fb_h)));
        log::info("{} frames; screenshot {}x{} -> {}", o.frames, fb_w, fb_h, o.screenshot.string());
      }
      glfwSwapBuffers(window.get());
      break;
    }
    glfwSwapBuffers(window.get());
  }
  return ok();
}

}  // namespace mvgsr::view
