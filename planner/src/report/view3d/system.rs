//! The manipulation system at one instant, drawn: the table, the obstacles, the PUMA
//! 560's links and wrist, the palm, the finger links and fingertips, the object in its
//! true shape, and at a plan step its contacts with their forces and friction cones.
//! The bodies are the collision model's ([`crate::mechanics::collision`]): the arm's
//! link capsules, the palm cylinder, finger link capsules between the finger's chain
//! points, fingertip balls.

use robot_model::Pose;

use super::canvas::{Canvas, Rgb, Surface};
use super::mesh::Mesh;
use crate::diagnostics::StepContact;
use crate::geometry::Vec3;
use crate::mechanics::contact::MotionKind;
use crate::playback::Played;
use crate::scene::Scene;

/// Per finger, as in the report's plots.
pub const FINGER_COLOURS: [Rgb; 3] = [Rgb(214, 39, 40), Rgb(31, 119, 180), Rgb(44, 160, 44)];
const OBJECT: Rgb = Rgb(245, 190, 70);
/// Every other octant of the object (its turn shows on a sphere).
const OBJECT_MARK: Rgb = Rgb(200, 90, 40);
const TABLE: Rgb = Rgb(196, 164, 120);
const OBSTACLE: Rgb = Rgb(125, 135, 160);
const ARM: Rgb = Rgb(205, 205, 210);
const PALM: Rgb = Rgb(95, 95, 105);
const INK: Rgb = Rgb(30, 30, 30);

/// The scene's meshes, built once per report.
pub struct SceneArt {
    /// The object, object frame.
    object: Option<Mesh>,
    /// The table slab, world.
    table: Option<Mesh>,
    /// The obstacles, world.
    obstacles: Vec<Mesh>,
    /// The palm cylinder, palm frame.
    palm: Option<Mesh>,
    /// Bounding radius of the object, m (sizes of arrows and cones).
    object_radius_m: f64,
}

impl SceneArt {
    /// The meshes of `scene`.
    pub fn new(scene: &Scene) -> Self {
        let table = scene.table.as_ref().map(|t| {
            let slab = Mesh::cuboid(
                [
                    t.half_extents_m[0],
                    t.half_extents_m[1],
                    t.thickness_m / 2.0,
                ],
                6,
            );
            slab.transformed(&t.pose_world.compose(&Pose::translation(Vec3::new(
                0.0,
                0.0,
                -t.thickness_m / 2.0,
            ))))
        });
        let obstacles = scene
            .obstacles
            .iter()
            .filter_map(|o| Some(Mesh::of_shape(&o.shape)?.transformed(&o.pose_world)))
            .collect();
        let palm_r = scene.hand.params().palm_radius_m + scene.link_radius_m;
        let object = Mesh::of_shape(&scene.object.shape).map(Mesh::with_octant_marks);
        let object_radius_m = object
            .as_ref()
            .map(|m| m.pts.iter().map(|p| p.norm()).fold(0.0, f64::max))
            .unwrap_or(0.05);
        SceneArt {
            object,
            table,
            obstacles,
            palm: Mesh::cylinder(palm_r, -scene.palm_thickness_m, 0.0, 24),
            object_radius_m,
        }
    }

    /// Bounding radius of the object, m.
    pub fn object_radius_m(&self) -> f64 {
        self.object_radius_m
    }
}

/// What is drawn at one instant.
pub struct Instant<'a> {
    /// Joints and object pose.
    pub played: Played,
    /// The contacts at a plan step (empty between steps).
    pub contacts: &'a [StepContact],
}

/// How much of the system a view draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detail {
    /// The arm's links.
    pub arm: bool,
    /// Contact forces (arrows) and friction cones.
    pub forces: bool,
    /// Finger labels with the motion of their contact.
    pub labels: bool,
    /// Arrow length per newton, m/N.
    pub arrow_m_per_n: f64,
}

/// World points that bound the system at `played`: for framing cameras.
pub fn bounds(scene: &Scene, art: &SceneArt, played: &Played, arm: bool) -> Vec<Vec3> {
    let palm = played.palm_world(scene);
    let mut pts: Vec<Vec3> = art
        .object
        .iter()
        .flat_map(|m| m.pts.iter().map(|p| played.object_world.transform_point(p)))
        .collect();
    for f in 0..3 {
        if let Some(chain) = scene.hand.points_palm_m(f, &played.finger_q_rad[f]) {
            pts.extend(chain.iter().map(|p| palm.transform_point(p)));
        }
    }
    pts.push(palm.pos_m);
    if let Some(m) = &art.palm {
        pts.extend(m.pts.iter().map(|p| palm.transform_point(p)));
    }
    if arm {
        for c in scene.arm.link_capsules(&played.arm_q_rad) {
            pts.push(scene.arm_base_world.transform_point(&c.a_m));
            pts.push(scene.arm_base_world.transform_point(&c.b_m));
        }
        if let Some(t) = &art.table {
            pts.extend(t.pts.iter().copied());
        }
        for o in &art.obstacles {
            pts.extend(o.pts.iter().copied());
        }
    }
    pts
}

/// The name of a contact's motion on the drawings.
pub fn motion_name(m: MotionKind) -> &'static str {
    match m {
        MotionKind::Resting => "resting",
        MotionKind::Rolling => "rolling",
        MotionKind::Spinning => "spinning",
        MotionKind::Sliding => "sliding",
    }
}

/// Draws the system at `at` on `canvas`.
pub fn draw(canvas: &mut Canvas, scene: &Scene, art: &SceneArt, at: &Instant, detail: Detail) {
    let solid = |colour| Surface {
        colour,
        opacity: 1.0,
        mark: None,
    };
    if let Some(t) = &art.table {
        canvas.mesh(t, solid(TABLE));
    }
    for o in &art.obstacles {
        canvas.mesh(o, solid(OBSTACLE));
    }
    let q = &at.played.arm_q_rad;
    let palm = at.played.palm_world(scene);
    if detail.arm {
        for c in scene.arm.link_capsules(q) {
            let (a, b) = (
                scene.arm_base_world.transform_point(&c.a_m),
                scene.arm_base_world.transform_point(&c.b_m),
            );
            canvas.rod(&a, &b, c.radius_m, ARM);
        }
        // The wrist: from its centre (DH frame 4) over the flange to the palm.
        let fr = scene.arm.frames(q);
        let wrist =
            [fr.link[4].pos_m, fr.link[6].pos_m].map(|p| scene.arm_base_world.transform_point(&p));
        canvas.rod(&wrist[0], &wrist[1], 0.035, ARM);
        canvas.rod(&wrist[1], &palm.pos_m, 0.03, ARM);
    }
    if let Some(p) = &art.palm {
        canvas.mesh(&p.transformed(&palm), solid(PALM));
    }
    let tip_r = scene.tip_radius_m();
    for (f, &colour) in FINGER_COLOURS.iter().enumerate() {
        let Some(chain) = scene.hand.points_palm_m(f, &at.played.finger_q_rad[f]) else {
            continue;
        };
        let w: Vec<Vec3> = chain.iter().map(|p| palm.transform_point(p)).collect();
        for link in 1..=3 {
            canvas.rod(
                &w[link],
                &w[link + 1],
                scene.link_radius_m,
                colour.shade(0.8),
            );
        }
        let contact = at.contacts.iter().find(|c| c.finger == f);
        let sliding = contact.is_some_and(|c| c.motion == MotionKind::Sliding);
        canvas.ball(&w[4], tip_r, colour, sliding.then_some(INK));
        if detail.labels {
            let motion = contact.map_or("free", |c| motion_name(c.motion));
            canvas.label_at(
                &(w[4] + (w[4] - palm.pos_m).normalize() * tip_r),
                &format!("f{} {motion}", f + 1),
                colour.shade(0.7),
            );
        }
    }
    if let Some(m) = &art.object {
        canvas.mesh(
            &m.transformed(&at.played.object_world),
            Surface {
                mark: Some(OBJECT_MARK),
                ..solid(OBJECT)
            },
        );
    }
    if detail.forces {
        draw_contacts(canvas, scene, art, at, detail);
    }
}

/// Contact points, the contact forces on the object as arrows ending at the contact,
/// and the friction cones (around the outward normal, half angle `atan(mu)`): an
/// admissible force's arrow lies inside its cone.
fn draw_contacts(canvas: &mut Canvas, scene: &Scene, art: &SceneArt, at: &Instant, detail: Detail) {
    let rot = at.played.object_world.rot;
    for c in at.contacts {
        let colour = FINGER_COLOURS[c.finger % 3];
        let p = Vec3::from(c.point_world_m);
        let outward = -(rot * Vec3::from(c.normal_obj));
        let mu = scene
            .contacts
            .iter()
            .find(|g| g.finger == c.finger)
            .map_or(scene.friction.finger_object, |g| g.mu);
        let cone = Mesh::cone(&p, &outward, mu.atan(), 0.6 * art.object_radius_m, 16);
        canvas.mesh(
            &cone,
            Surface {
                colour,
                opacity: 0.18,
                mark: None,
            },
        );
        canvas.ball(&p, 0.15 * scene.tip_radius_m(), INK, None);
        if let Some(f) = c.force_world_n {
            let f = Vec3::from(f);
            canvas.arrow(&(p - f * detail.arrow_m_per_n), &p, colour.shade(0.6));
        }
    }
}
