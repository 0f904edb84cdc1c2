//! Perspective views of a plan, drawn as SVG without a renderer: the whole work cell
//! (PUMA 560, table, obstacles, hand and object) and two close-ups of the hand and the
//! object, from fixed cameras chosen once per plan so that frames compare: the side
//! close-up looks across the palm's axis and across the object's travel, the top
//! close-up from 65 degrees up, the work cell across the arm. Every view shows the
//! object's path (dashed) and the fingertips' paths; at a plan step the contacts, their
//! forces and friction cones, and the motion of each finger.
//!
//! Modules: [`camera`] (pinhole projection, framing), [`mesh`] (the bodies' triangle
//! meshes), [`canvas`] (depth-ordered SVG), [`system`] (what is drawn at an instant).

pub mod camera;
pub mod canvas;
pub mod mesh;
pub mod system;

use std::cell::RefCell;
use std::fmt::Write as _;

use protocol::plan::Plan;

use crate::diagnostics::{Diagnostics, StepContact};
use crate::geometry::Vec3;
use crate::playback::{Playback, Played};
use crate::scene::Scene;
use camera::{Camera, Direction};
use canvas::{Canvas, Rgb, svg_document};
use system::{Detail, FINGER_COLOURS, Instant, SceneArt, motion_name};

/// The fixed views of a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// The whole work cell.
    Workcell,
    /// The hand and the object from the side.
    HandSide,
    /// The hand and the object from above.
    HandTop,
}

impl View {
    /// All views.
    pub const ALL: [View; 3] = [View::Workcell, View::HandSide, View::HandTop];

    /// File name stem (`view-hand-side`).
    pub fn stem(self) -> &'static str {
        match self {
            View::Workcell => "view-workcell",
            View::HandSide => "view-hand-side",
            View::HandTop => "view-hand-top",
        }
    }

    /// What it shows, for captions.
    pub fn title(self) -> &'static str {
        match self {
            View::Workcell => "work cell",
            View::HandSide => "hand, side",
            View::HandTop => "hand, top",
        }
    }
}

/// Image size of a view, px.
const VIEW_PX: (f64, f64) = (640.0, 480.0);
/// Image size of a panel of a motion sequence, px.
const PANEL_PX: (f64, f64) = (400.0, 320.0);
/// Columns of a motion sequence.
const SEQUENCE_COLUMNS: usize = 4;

/// A camera framed for a view on an image of a size (px).
type FramedCamera = (View, (f64, f64), Camera);

/// A plan ready to be drawn: its scene's meshes, its motion and the cameras.
pub struct PlanViews<'a> {
    scene: &'a Scene,
    art: SceneArt,
    plan: &'a Plan,
    diagnostics: &'a Diagnostics,
    directions: [Direction; 3],
    /// Per view: framing points over the whole plan.
    extents: [Vec<Vec3>; 3],
    arrow_m_per_n: f64,
    /// The system at every plan step.
    played: Vec<Played>,
    /// Per finger: the fingertip centre at every step, world.
    tip_paths: [Vec<Vec3>; 3],
    object_path: Vec<Vec3>,
    /// The cameras framed so far, per view and image size (framing projects every
    /// extent point twice; a report draws each view at one or two sizes many times).
    cameras: RefCell<Vec<FramedCamera>>,
}

impl<'a> PlanViews<'a> {
    /// The views of `plan` (planned for `scene`, with its `diagnostics`).
    pub fn new(scene: &'a Scene, plan: &'a Plan, diagnostics: &'a Diagnostics) -> Self {
        let art = SceneArt::new(scene);
        let playback = Playback::new(plan);
        let played: Vec<Played> = (0..plan.steps.len()).map(|k| playback.at(k, 0.0)).collect();
        let mut hand_pts = Vec::new();
        let mut cell_pts = Vec::new();
        let mut tip_paths: [Vec<Vec3>; 3] = Default::default();
        for p in &played {
            hand_pts.extend(system::bounds(scene, &art, p, false));
            cell_pts.extend(system::bounds(scene, &art, p, true));
            let palm = p.palm_world(scene);
            for (f, path) in tip_paths.iter_mut().enumerate() {
                if let Some(t) = scene.hand.tip_palm_m(f, &p.finger_q_rad[f]) {
                    path.push(palm.transform_point(&t));
                }
            }
        }
        let object_path: Vec<Vec3> = played.iter().map(|p| p.object_world.pos_m).collect();
        let fmax = diagnostics
            .steps
            .iter()
            .flat_map(|s| s.contacts.iter())
            .filter_map(|c| c.force_world_n.map(|f| Vec3::from(f).norm()))
            .fold(1e-9, f64::max);
        let arrow_m_per_n = 1.2 * art.object_radius_m() / fmax;
        let directions = choose_directions(scene, &played);
        PlanViews {
            scene,
            art,
            plan,
            diagnostics,
            directions,
            extents: [cell_pts, hand_pts.clone(), hand_pts],
            arrow_m_per_n,
            played,
            tip_paths,
            object_path,
            cameras: RefCell::new(Vec::new()),
        }
    }

    fn camera(&self, view: View, size_px: (f64, f64)) -> Camera {
        let mut cameras = self.cameras.borrow_mut();
        if let Some(&(_, _, cam)) = cameras.iter().find(|c| c.0 == view && c.1 == size_px) {
            return cam;
        }
        let i = view as usize;
        let cam = Camera::framing(self.directions[i], &self.extents[i], size_px, 0.9);
        cameras.push((view, size_px, cam));
        cam
    }

    /// Plan steps.
    pub fn steps(&self) -> usize {
        self.plan.steps.len()
    }

    /// The body of `view` at plan step `k` on an image of `size_px`.
    fn draw_step(&self, view: View, k: usize, size_px: (f64, f64)) -> String {
        let cam = self.camera(view, size_px);
        let mut canvas = Canvas::new(&cam);
        let k = k.min(self.steps().saturating_sub(1));
        let Some(&played) = self.played.get(k) else {
            return canvas.body();
        };
        let contacts: &[StepContact] = self
            .diagnostics
            .steps
            .get(k)
            .map_or(&[], |s| s.contacts.as_slice());
        let close = view != View::Workcell;
        let detail = Detail {
            arm: true,
            forces: close,
            labels: close,
            arrow_m_per_n: self.arrow_m_per_n,
        };
        system::draw(
            &mut canvas,
            self.scene,
            &self.art,
            &Instant { played, contacts },
            detail,
        );
        canvas.path(&self.object_path, Rgb(60, 60, 60), 1.5, true);
        for (f, path) in self.tip_paths.iter().enumerate() {
            canvas.path(path, FINGER_COLOURS[f], 1.5, false);
        }
        canvas.body()
    }

    /// `view` at plan step `k`, a whole SVG document with its caption.
    pub fn view_svg(&self, view: View, k: usize) -> String {
        let mut body = self.draw_step(view, k, VIEW_PX);
        let _ = write!(
            body,
            "<text x=\"10\" y=\"20\" font-family=\"sans-serif\" font-size=\"14\">{} · {} · {}</text>",
            report_page::escape(&self.diagnostics.scene),
            view.title(),
            report_page::escape(&self.step_caption(k))
        );
        svg_document(VIEW_PX, &body)
    }

    /// Plan time, segment and the contacts' motions at step `k`.
    pub fn step_caption(&self, k: usize) -> String {
        let t = self.plan.steps.get(k).map_or(0.0, |s| f64::from(s.t_s));
        let motions: Vec<String> = self
            .diagnostics
            .steps
            .get(k)
            .map(|s| {
                s.contacts
                    .iter()
                    .map(|c| format!("f{} {}", c.finger + 1, motion_name(c.motion)))
                    .collect()
            })
            .unwrap_or_default();
        let segment = self.interval_at_step(k).map_or(String::new(), |(s, i)| {
            format!(", segment {} interval {}", s + 1, i + 1)
        });
        format!(
            "t = {t:.2} s, step {}/{}{segment}{}{}",
            k,
            self.steps().saturating_sub(1),
            if motions.is_empty() { "" } else { ": " },
            motions.join(", ")
        )
    }

    /// The (segment, interval) whose end is step `k`.
    fn interval_at_step(&self, k: usize) -> Option<(usize, usize)> {
        let t = f64::from(self.plan.steps.get(k)?.t_s);
        self.diagnostics
            .intervals
            .iter()
            .find(|iv| (iv.t_end_s - t).abs() < 1e-4)
            .map(|iv| (iv.segment, iv.interval))
    }

    /// Segments of the plan.
    pub fn segments(&self) -> usize {
        self.diagnostics
            .intervals
            .iter()
            .map(|iv| iv.segment + 1)
            .max()
            .unwrap_or(0)
    }

    /// The motion sequence of segment `s` (the paper's Fig. 3): the side close-up at the
    /// segment's start and at each of its interval ends, with each finger's motion.
    pub fn sequence_svg(&self, s: usize) -> String {
        let step_of = |t: f64| {
            self.plan
                .steps
                .iter()
                .position(|st| (f64::from(st.t_s) - t).abs() < 1e-4)
        };
        let mut steps: Vec<usize> = self
            .diagnostics
            .intervals
            .iter()
            .filter(|iv| iv.segment == s)
            .filter_map(|iv| step_of(iv.t_end_s))
            .collect();
        // The segment starts where the one before it ended (the plan's start for the
        // first).
        let start = self
            .diagnostics
            .intervals
            .iter()
            .filter(|iv| iv.segment + 1 == s)
            .filter_map(|iv| step_of(iv.t_end_s))
            .max()
            .unwrap_or(0);
        steps.insert(0, start);
        let cols = steps.len().clamp(1, SEQUENCE_COLUMNS);
        let rows = steps.len().div_ceil(cols).max(1);
        let caption_px = 34.0;
        let size = (
            PANEL_PX.0 * cols as f64,
            (PANEL_PX.1 + caption_px) * rows as f64 + 30.0,
        );
        let mut body = format!(
            "<text x=\"10\" y=\"20\" font-family=\"sans-serif\" font-size=\"15\">{}: segment {} of {}, hand from the side (thick ring: sliding finger)</text>\n",
            report_page::escape(&self.diagnostics.scene),
            s + 1,
            self.segments()
        );
        for (n, &k) in steps.iter().enumerate() {
            let (x, y) = (
                PANEL_PX.0 * (n % cols) as f64,
                30.0 + (PANEL_PX.1 + caption_px) * (n / cols) as f64,
            );
            let caption = self.step_caption(k);
            let (line1, line2) = caption.split_once(": ").unwrap_or((&caption, ""));
            let _ = writeln!(
                body,
                "<svg x=\"{x:.0}\" y=\"{y:.0}\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\">\
                 <rect width=\"100%\" height=\"100%\" fill=\"white\" stroke=\"#ccc\"/>{}\
                 <text x=\"6\" y=\"{t1:.0}\" font-family=\"sans-serif\" font-size=\"12\">{}</text>\
                 <text x=\"6\" y=\"{t2:.0}\" font-family=\"sans-serif\" font-size=\"12\">{}</text></svg>",
                self.draw_step(View::HandSide, k, PANEL_PX),
                report_page::escape(line1),
                report_page::escape(line2),
                w = PANEL_PX.0,
                h = PANEL_PX.1 + caption_px,
                t1 = PANEL_PX.1 + 13.0,
                t2 = PANEL_PX.1 + 28.0,
            );
        }
        svg_document(size, &body)
    }

    /// Frames of the report's player: per plan step (at most `max_frames`, evenly
    /// chosen), the side close-up beside the work cell.
    pub fn player_frames(&self, max_frames: usize) -> Vec<report_page::Frame> {
        let n = self.steps();
        let picks: Vec<usize> = if n <= max_frames {
            (0..n).collect()
        } else {
            (0..max_frames)
                .map(|i| i * (n - 1) / (max_frames - 1).max(1))
                .collect()
        };
        let half = (VIEW_PX.0 * 0.75, VIEW_PX.1 * 0.75);
        picks
            .into_iter()
            .map(|k| {
                let body = format!(
                    "<svg width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\">{}</svg>\
                     <svg x=\"{w:.0}\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\">{}</svg>",
                    self.draw_step(View::HandSide, k, half),
                    self.draw_step(View::Workcell, k, half),
                    w = half.0,
                    h = half.1
                );
                report_page::Frame {
                    label: self.step_caption(k),
                    svg: svg_document((2.0 * half.0, half.1), &body),
                }
            })
            .collect()
    }
}

/// The three cameras' directions: the side close-up as far as possible across the
/// palm's axis and across the object's travel, 20 degrees up; the top close-up 65
/// degrees up, 30 degrees round from it; the work cell across the vertical plane
/// through the arm's base and the object, 25 degrees up.
fn choose_directions(scene: &Scene, played: &[Played]) -> [Direction; 3] {
    let (first, last) = (played.first(), played.last());
    let palm_axis = first.map_or(Vec3::z(), |p| {
        p.palm_world(scene).rot.column(2).into_owned()
    });
    let travel = match (first, last) {
        (Some(a), Some(b)) => b.object_world.pos_m - a.object_world.pos_m,
        _ => Vec3::zeros(),
    };
    let travel = if travel.norm() > 5e-3 {
        travel.normalize()
    } else {
        Vec3::zeros()
    };
    let side_elevation = 20f64.to_radians();
    let side = (0..24)
        .map(|i| Direction {
            azimuth_rad: (i as f64 * 15.0).to_radians(),
            elevation_rad: side_elevation,
        })
        .min_by(|a, b| {
            let score = |d: &Direction| {
                let v = d.towards_eye();
                v.dot(&palm_axis).powi(2) + v.dot(&travel).powi(2)
            };
            score(a).total_cmp(&score(b))
        })
        .unwrap_or(Direction {
            azimuth_rad: 0.0,
            elevation_rad: side_elevation,
        });
    let object = first.map_or(Vec3::zeros(), |p| p.object_world.pos_m);
    let reach = object - scene.arm_base_world.pos_m;
    let cell = Direction {
        azimuth_rad: reach.y.atan2(reach.x) - std::f64::consts::FRAC_PI_2,
        elevation_rad: 25f64.to_radians(),
    };
    let top = Direction {
        azimuth_rad: side.azimuth_rad + 30f64.to_radians(),
        elevation_rad: 65f64.to_radians(),
    };
    [cell, side, top]
}
