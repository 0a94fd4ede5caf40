//! Anti-aliased top-down rendering of the workspace `[-1, 1]^2` with tiny-skia.
//!
//! The static part of a scene (background, walls, obstacles) is drawn once into
//! a cached pixmap; each frame copies it and draws the agent on top, which keeps
//! step + render well above 20k frames/s at 64x64.

use tiny_skia::{Color, FillRule, LineCap, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::SimError;

pub const WHITE: [u8; 3] = [255, 255, 255];
pub const WALL: [u8; 3] = [70, 70, 70];
pub const OBSTACLE: [u8; 3] = [210, 30, 30];
pub const AGENT: [u8; 3] = [0, 160, 0];
pub const ARM: [u8; 3] = [30, 60, 210];
/// The cable's gripper: orange, unlike every other colour of the scenes.
pub const GRIPPER: [u8; 3] = [240, 140, 0];

/// A pixmap with the world-to-pixel transform of the `[-1, 1]^2` workspace
/// (`y` up, top row first).
pub struct Canvas {
    pixmap: Pixmap,
    size: usize,
}

fn paint(color: [u8; 3]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(color[0], color[1], color[2], 255));
    p.anti_alias = true;
    p
}

impl Canvas {
    pub fn new(size: usize) -> Result<Self, SimError> {
        let side = u32::try_from(size)
            .ok()
            .filter(|&s| (8..=4096).contains(&s))
            .ok_or_else(|| SimError::Invalid(format!("resolution {size} must be in 8..=4096")))?;
        let pixmap = Pixmap::new(side, side)
            .ok_or_else(|| SimError::Invalid(format!("cannot allocate a {size}x{size} image")))?;
        Ok(Canvas { pixmap, size })
    }

    pub fn size(&self) -> usize {
        self.size
    }

    /// World units to pixels: `[-1, 1]` maps onto `[0, size]`.
    fn transform(&self) -> Transform {
        let s = self.size as f32 / 2.0;
        Transform::from_row(s, 0.0, 0.0, -s, s, s)
    }

    pub fn clear(&mut self, color: [u8; 3]) {
        self.pixmap
            .fill(Color::from_rgba8(color[0], color[1], color[2], 255));
    }

    pub fn copy_from(&mut self, other: &Canvas) {
        self.pixmap.data_mut().copy_from_slice(other.pixmap.data());
    }

    /// Axis-aligned box given by its corners in world coordinates.
    pub fn fill_box(&mut self, min: [f32; 2], max: [f32; 2], color: [u8; 3]) {
        if let Some(rect) = Rect::from_ltrb(min[0], min[1], max[0], max[1]) {
            let t = self.transform();
            self.pixmap.fill_rect(rect, &paint(color), t, None);
        }
    }

    pub fn fill_circle(&mut self, center: [f32; 2], radius: f32, color: [u8; 3]) {
        if let Some(path) = PathBuilder::from_circle(center[0], center[1], radius) {
            let t = self.transform();
            self.pixmap
                .fill_path(&path, &paint(color), FillRule::Winding, t, None);
        }
    }

    /// A capsule: the segment `a-b` thickened by `radius`, round ends.
    pub fn capsule(&mut self, a: [f32; 2], b: [f32; 2], radius: f32, color: [u8; 3]) {
        let mut pb = PathBuilder::new();
        pb.move_to(a[0], a[1]);
        pb.line_to(b[0], b[1]);
        if let Some(path) = pb.finish() {
            let stroke = Stroke {
                width: 2.0 * radius,
                line_cap: LineCap::Round,
                ..Stroke::default()
            };
            let t = self.transform();
            self.pixmap
                .stroke_path(&path, &paint(color), &stroke, t, None);
        }
    }

    /// A polyline of thickness `width` (world units), for drawing plans.
    pub fn polyline(&mut self, points: &[[f32; 2]], width: f32, color: [u8; 3]) {
        let mut pb = PathBuilder::new();
        let Some(first) = points.first() else { return };
        pb.move_to(first[0], first[1]);
        for p in &points[1..] {
            pb.line_to(p[0], p[1]);
        }
        if let Some(path) = pb.finish() {
            let stroke = Stroke {
                width,
                line_cap: LineCap::Round,
                ..Stroke::default()
            };
            let t = self.transform();
            self.pixmap
                .stroke_path(&path, &paint(color), &stroke, t, None);
        }
    }

    /// Copy into an RGB buffer of `size * size * 3` bytes. The background is
    /// opaque, so premultiplied and straight colour coincide.
    pub fn write_rgb(&self, out: &mut [u8]) -> Result<(), SimError> {
        let expected = self.size * self.size * 3;
        if out.len() != expected {
            return Err(SimError::Buffer {
                got: out.len(),
                expected,
                what: "RGB image",
            });
        }
        for (dst, src) in out
            .chunks_exact_mut(3)
            .zip(self.pixmap.data().chunks_exact(4))
        {
            dst.copy_from_slice(&src[..3]);
        }
        Ok(())
    }

    pub fn pixmap(&self) -> &Pixmap {
        &self.pixmap
    }
}

/// An env's two canvases: the static scene (walls, obstacles), redrawn only
/// when it changes (a new context), and the frame each render draws the
/// agent into, over a copy of the scene.
pub struct SceneCanvas {
    /// The static scene.
    pub scene: Canvas,
    frame: Canvas,
}

impl SceneCanvas {
    pub fn new(resolution: usize) -> Result<Self, SimError> {
        Ok(SceneCanvas {
            scene: Canvas::new(resolution)?,
            frame: Canvas::new(resolution)?,
        })
    }

    /// Image side in pixels.
    pub fn size(&self) -> usize {
        self.frame.size()
    }

    /// The scene with the agent drawn by `draw` over it, into `out` (RGB).
    pub fn render(
        &mut self,
        out: &mut [u8],
        draw: impl FnOnce(&mut Canvas),
    ) -> Result<(), SimError> {
        self.frame.copy_from(&self.scene);
        draw(&mut self.frame);
        self.frame.write_rgb(out)
    }

    /// The scene alone, into `out` (RGB).
    pub fn render_scene(&self, out: &mut [u8]) -> Result<(), SimError> {
        self.scene.write_rgb(out)
    }
}

/// World position to (fractional) pixel coordinates `(column, row)`, matching
/// [`Canvas`]: pixel `(c, r)` covers `[c, c+1) x [r, r+1)`.
pub fn world_to_pixel(p: [f32; 2], size: usize) -> [f32; 2] {
    let s = size as f32 / 2.0;
    [(p[0] + 1.0) * s, (1.0 - p[1]) * s]
}

impl Canvas {
    /// A canvas holding an RGB image (`size * size * 3` bytes).
    pub fn from_rgb(size: usize, rgb: &[u8]) -> Result<Canvas, SimError> {
        let mut c = Canvas::new(size)?;
        if rgb.len() != size * size * 3 {
            return Err(SimError::Buffer {
                got: rgb.len(),
                expected: size * size * 3,
                what: "RGB image",
            });
        }
        for (dst, src) in c
            .pixmap
            .data_mut()
            .chunks_exact_mut(4)
            .zip(rgb.chunks_exact(3))
        {
            dst[..3].copy_from_slice(src);
            dst[3] = 255;
        }
        Ok(c)
    }

    /// Outline of a circle, for goal markers.
    pub fn ring(&mut self, center: [f32; 2], radius: f32, width: f32, color: [u8; 3]) {
        if let Some(path) = PathBuilder::from_circle(center[0], center[1], radius) {
            let stroke = Stroke {
                width,
                ..Stroke::default()
            };
            let t = self.transform();
            self.pixmap
                .stroke_path(&path, &paint(color), &stroke, t, None);
        }
    }
}

/// Tile square RGB images (all `tile` pixels wide) into a grid with a grey gap.
pub fn tile_images(images: &[Vec<u8>], tile: usize, cols: usize) -> (usize, usize, Vec<u8>) {
    let gap = 2;
    let cols = cols.max(1).min(images.len().max(1));
    let rows = images.len().div_ceil(cols).max(1);
    let (w, h) = (cols * (tile + gap) + gap, rows * (tile + gap) + gap);
    let mut out = vec![180u8; w * h * 3];
    for (k, img) in images.iter().enumerate() {
        let (ox, oy) = (
            gap + (k % cols) * (tile + gap),
            gap + (k / cols) * (tile + gap),
        );
        for r in 0..tile {
            let src = &img[r * tile * 3..(r + 1) * tile * 3];
            let at = ((oy + r) * w + ox) * 3;
            out[at..at + tile * 3].copy_from_slice(src);
        }
    }
    (w, h, out)
}

/// Save an RGB image as PNG, atomically.
pub fn save_png(
    path: &std::path::Path,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> Result<(), SimError> {
    let (w, h) = (
        u32::try_from(width).unwrap_or(0),
        u32::try_from(height).unwrap_or(0),
    );
    let mut pixmap = Pixmap::new(w, h)
        .ok_or_else(|| SimError::Invalid(format!("cannot make a {width}x{height} image")))?;
    for (dst, src) in pixmap
        .data_mut()
        .chunks_exact_mut(4)
        .zip(rgb.chunks_exact(3))
    {
        dst[..3].copy_from_slice(src);
        dst[3] = 255;
    }
    let bytes = pixmap
        .encode_png()
        .map_err(|e| SimError::file(path, format!("PNG encoding failed: {e}")))?;
    crate::npz::write_atomic(path, |f| std::io::Write::write_all(f, &bytes))
}
