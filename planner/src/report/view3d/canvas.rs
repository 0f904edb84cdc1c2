//! Drawing in depth order: primitives in world coordinates are projected by a
//! [`Camera`], shaded, and written as SVG from the farthest to the nearest (the
//! painter's algorithm; meshes are fine enough that their facets sort well).

use std::fmt::Write as _;

use super::camera::{Camera, Projected};
use super::mesh::Mesh;
use crate::geometry::Vec3;

/// A colour, 0..=255 per channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// This colour with its brightness scaled by `k` (clamped).
    pub fn shade(self, k: f64) -> Rgb {
        let f = |c: u8| (f64::from(c) * k).round().clamp(0.0, 255.0) as u8;
        Rgb(f(self.0), f(self.1), f(self.2))
    }

    fn css(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// One drawn element and its depth (m from the eye).
struct Item {
    depth_m: f64,
    svg: String,
}

/// Points per separately sorted piece of a [`Canvas::path`].
const PATH_PIECE: usize = 8;

/// What a view has drawn so far.
pub struct Canvas<'c> {
    cam: &'c Camera,
    items: Vec<Item>,
    overlay: String,
}

/// How a mesh is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// Base colour (lit by the camera's light).
    pub colour: Rgb,
    /// Opacity 0..=1; translucent surfaces show their back faces too.
    pub opacity: f64,
    /// The colour of the mesh's marked triangles ([`Mesh::marked`]).
    pub mark: Option<Rgb>,
}

impl<'c> Canvas<'c> {
    /// An empty drawing for `cam`.
    pub fn new(cam: &'c Camera) -> Self {
        Canvas {
            cam,
            items: Vec::new(),
            overlay: String::new(),
        }
    }

    fn push(&mut self, depth_m: f64, svg: String) {
        self.items.push(Item { depth_m, svg });
    }

    /// `mesh` (world), flat shaded; opaque meshes without their back faces.
    pub fn mesh(&mut self, mesh: &Mesh, surface: Surface) {
        let light = self.cam.light();
        for (i, t) in mesh.tris.iter().enumerate() {
            let [a, b, c] = t.map(|i| mesh.pts[i]);
            let n = (b - a).cross(&(c - a));
            let Some(n) = n.try_normalize(1e-18) else {
                continue;
            };
            let centroid = (a + b + c) / 3.0;
            let facing = n.dot(&(self.cam.eye_m() - centroid)) > 0.0;
            if !facing && surface.opacity >= 1.0 {
                continue;
            }
            let Some(p) = [a, b, c]
                .iter()
                .map(|v| self.cam.project(v))
                .collect::<Option<Vec<Projected>>>()
            else {
                continue;
            };
            let lit = if facing { n } else { -n };
            let k = 0.35 + 0.75 * lit.dot(&light).max(0.0);
            let colour = match surface.mark {
                Some(mark) if mesh.marked.get(i).copied().unwrap_or(false) => mark,
                _ => surface.colour,
            };
            let fill = colour.shade(k).css();
            let depth = (p[0].depth_m + p[1].depth_m + p[2].depth_m) / 3.0;
            let pts = format!(
                "{:.0},{:.0} {:.0},{:.0} {:.0},{:.0}",
                p[0].x, p[0].y, p[1].x, p[1].y, p[2].x, p[2].y
            );
            let svg = if surface.opacity >= 1.0 {
                // The stroke in the fill's colour (0.6 px, [`svg_document`]) closes the
                // hairlines between facets.
                format!("<polygon points=\"{pts}\" fill=\"{fill}\" stroke=\"{fill}\"/>")
            } else {
                format!(
                    "<polygon points=\"{pts}\" fill=\"{fill}\" fill-opacity=\"{:.2}\"/>",
                    surface.opacity
                )
            };
            self.push(depth, svg);
        }
    }

    /// A rod from `a` to `b` (world) of radius `radius_m`: a thick line with round caps
    /// and a darker rim.
    pub fn rod(&mut self, a: &Vec3, b: &Vec3, radius_m: f64, colour: Rgb) {
        let (Some(pa), Some(pb)) = (self.cam.project(a), self.cam.project(b)) else {
            return;
        };
        let depth = (pa.depth_m + pb.depth_m) / 2.0;
        let w = 2.0 * self.cam.scale_px(radius_m, depth);
        let line = |width: f64, c: Rgb| {
            format!(
                "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-width=\"{width:.1}\"/>",
                pa.x,
                pa.y,
                pb.x,
                pb.y,
                c.css()
            )
        };
        let svg = format!(
            "<g>{}{}</g>",
            line(w + 1.5, colour.shade(0.55)),
            line(w, colour)
        );
        self.push(depth, svg);
    }

    /// A ball of radius `radius_m` at `c` (world); `ring` draws its outline thick.
    pub fn ball(&mut self, c: &Vec3, radius_m: f64, colour: Rgb, ring: Option<Rgb>) {
        let Some(p) = self.cam.project(c) else { return };
        let r = self.cam.scale_px(radius_m, p.depth_m).max(1.0);
        let (stroke, width) = match ring {
            Some(col) => (col, 3.0),
            None => (colour.shade(0.5), 1.0),
        };
        let svg = format!(
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{r:.1}\" fill=\"{}\" stroke=\"{}\" stroke-width=\"{width}\"/>",
            p.x,
            p.y,
            colour.css(),
            stroke.css()
        );
        self.push(p.depth_m - radius_m, svg);
    }

    /// A polyline through `pts` (world), `width_px` wide, dashed when `dashed`; sorted in
    /// pieces of [`PATH_PIECE`] points, so that bodies in front of a part of it hide it.
    pub fn path(&mut self, pts: &[Vec3], colour: Rgb, width_px: f64, dashed: bool) {
        let dash = if dashed {
            " stroke-dasharray=\"4 3\""
        } else {
            ""
        };
        let projected: Vec<Projected> = pts.iter().filter_map(|p| self.cam.project(p)).collect();
        let step = PATH_PIECE - 1;
        let mut start = 0;
        while start + 1 < projected.len() {
            let piece = &projected[start..(start + PATH_PIECE).min(projected.len())];
            let mut points = String::new();
            for q in piece {
                let _ = write!(points, "{:.1},{:.1} ", q.x, q.y);
            }
            let depth = piece.iter().map(|q| q.depth_m).sum::<f64>() / piece.len() as f64;
            let svg = format!(
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{width_px}\"{dash}/>",
                points.trim_end(),
                colour.css()
            );
            self.push(depth, svg);
            start += step;
        }
    }

    /// An arrow from `tail` to `head` (world).
    pub fn arrow(&mut self, tail: &Vec3, head: &Vec3, colour: Rgb) {
        let (Some(a), Some(b)) = (self.cam.project(tail), self.cam.project(head)) else {
            return;
        };
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let l = dx.hypot(dy);
        if l < 1e-6 {
            return;
        }
        let (ux, uy) = (dx / l, dy / l);
        let h = (0.3 * l).clamp(3.0, 9.0);
        let wing = |s: f64| {
            (
                b.x - h * (ux * 0.87 - s * uy * 0.5),
                b.y - h * (uy * 0.87 + s * ux * 0.5),
            )
        };
        let (l1, l2) = (wing(1.0), wing(-1.0));
        let c = colour.css();
        let svg = format!(
            "<g><line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{c}\" stroke-width=\"2\"/>\
             <polygon points=\"{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}\" fill=\"{c}\"/></g>",
            a.x, a.y, b.x, b.y, b.x, b.y, l1.0, l1.1, l2.0, l2.1
        );
        // Arrows end on the object's surface: drawn just in front of it.
        self.push(b.depth_m.min(a.depth_m) - 1e-4, svg);
    }

    /// A label at `p` (world), drawn over everything.
    pub fn label_at(&mut self, p: &Vec3, text: &str, colour: Rgb) {
        if let Some(q) = self.cam.project(p) {
            self.text(q.x + 6.0, q.y - 6.0, text, colour, 12.0);
        }
    }

    /// Text at image position (`x`, `y`) px, drawn over everything.
    pub fn text(&mut self, x: f64, y: f64, text: &str, colour: Rgb, size_px: f64) {
        let _ = write!(
            self.overlay,
            "<text x=\"{x:.1}\" y=\"{y:.1}\" font-family=\"sans-serif\" font-size=\"{size_px}\" fill=\"{}\" stroke=\"white\" stroke-width=\"3\" paint-order=\"stroke\">{}</text>",
            colour.css(),
            report_page::escape(text)
        );
    }

    /// The drawing as the body of an SVG element (farthest first, then the overlay).
    pub fn body(mut self) -> String {
        self.items.sort_by(|a, b| b.depth_m.total_cmp(&a.depth_m));
        let mut out = String::new();
        for it in &self.items {
            out.push_str(&it.svg);
            out.push('\n');
        }
        out.push_str(&self.overlay);
        out
    }
}

/// An SVG document of `size_px` with a white background around `body`. Its strokes
/// are round and 0.6 px wide unless an element says otherwise: the facets' strokes
/// (in their fill's colour, closing the hairlines between them) inherit it.
pub fn svg_document(size_px: (f64, f64), body: &str) -> String {
    let (w, h) = size_px;
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\" stroke-width=\"0.6\" stroke-linejoin=\"round\" stroke-linecap=\"round\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{body}</svg>\n"
    )
}
