//! Draws one frame of a synthetic video as RGB bytes: simple figures with visible hands,
//! the box, a speech bubble for who talks, and the frame number in a corner. The figures
//! are drawn from the same poses as the scene document, so the annotation is exact.

use super::script::{Pose, REF_H, REF_W, layout};
use crate::scene::Rect;

/// `Animation`: identical figures, as the paper's animated men; `LiveAction`: four distinct
/// people, each with their own colours throughout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Animation,
    LiveAction,
}

impl Style {
    pub const BOTH: [Style; 2] = [Style::Animation, Style::LiveAction];

    pub fn name(self) -> &'static str {
        match self {
            Style::Animation => "animation",
            Style::LiveAction => "live_action",
        }
    }
}

type Rgb = [u8; 3];

struct Canvas<'a> {
    px: &'a mut [u8],
    width: usize,
    height: usize,
    sx: f32,
    sy: f32,
}

impl Canvas<'_> {
    fn put(&mut self, x: usize, y: usize, c: Rgb) {
        let i = (y * self.width + x) * 3;
        self.px[i..i + 3].copy_from_slice(&c);
    }

    /// The pixel span covering reference coordinates `a..b` on one axis.
    fn span(a: f32, b: f32, scale: f32, limit: usize) -> std::ops::Range<usize> {
        let lo = (a * scale).round().clamp(0.0, limit as f32) as usize;
        let hi = (b * scale).round().clamp(0.0, limit as f32) as usize;
        lo..hi
    }

    fn rect(&mut self, r: Rect, c: Rgb) {
        for y in Self::span(r.y, r.y + r.h, self.sy, self.height) {
            for x in Self::span(r.x, r.x + r.w, self.sx, self.width) {
                self.put(x, y, c);
            }
        }
    }

    /// Fills the pixels whose centres `inside` accepts (in reference coordinates) within
    /// the bounding box `r`.
    fn shape(&mut self, r: Rect, c: Rgb, inside: impl Fn(f32, f32) -> bool) {
        for y in Self::span(r.y, r.y + r.h, self.sy, self.height) {
            for x in Self::span(r.x, r.x + r.w, self.sx, self.width) {
                let (rx, ry) = ((x as f32 + 0.5) / self.sx, (y as f32 + 0.5) / self.sy);
                if inside(rx, ry) {
                    self.put(x, y, c);
                }
            }
        }
    }

    fn ellipse(&mut self, cx: f32, cy: f32, rx: f32, ry: f32, c: Rgb) {
        let bounds = Rect {
            x: cx - rx,
            y: cy - ry,
            w: 2.0 * rx,
            h: 2.0 * ry,
        };
        self.shape(bounds, c, |x, y| {
            let (dx, dy) = ((x - cx) / rx, (y - cy) / ry);
            dx * dx + dy * dy <= 1.0
        });
    }

    /// A thick line from (x0, y0) to (x1, y1): an arm.
    fn line(&mut self, (x0, y0): (f32, f32), (x1, y1): (f32, f32), thick: f32, c: Rgb) {
        let bounds = Rect {
            x: x0.min(x1) - thick,
            y: y0.min(y1) - thick,
            w: (x1 - x0).abs() + 2.0 * thick,
            h: (y1 - y0).abs() + 2.0 * thick,
        };
        let (dx, dy) = (x1 - x0, y1 - y0);
        let len2 = (dx * dx + dy * dy).max(1e-6);
        self.shape(bounds, c, |x, y| {
            let t = (((x - x0) * dx + (y - y0) * dy) / len2).clamp(0.0, 1.0);
            let (px, py) = (x0 + t * dx - x, y0 + t * dy - y);
            px * px + py * py <= thick * thick / 4.0
        });
    }
}

/// A 3×5 pixel font for the frame counter.
const DIGITS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b010, 0b010, 0b010],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// The frame number, large enough to be read back from a 640×360 encode (tests decode it).
fn counter(c: &mut Canvas, frame: u32) {
    let cell = 16.0;
    let text = format!("{frame:04}");
    c.rect(
        Rect {
            x: 16.0,
            y: 16.0,
            w: text.len() as f32 * 4.0 * cell + cell,
            h: 7.0 * cell,
        },
        [20, 20, 20],
    );
    for (i, ch) in text.bytes().enumerate() {
        let glyph = DIGITS[(ch - b'0') as usize];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) != 0 {
                    let r = Rect {
                        x: 16.0 + cell + (i as f32 * 4.0 + col as f32) * cell,
                        y: 16.0 + cell + row as f32 * cell,
                        w: cell,
                        h: cell,
                    };
                    c.rect(r, [250, 250, 250]);
                }
            }
        }
    }
}

struct Look {
    shirt: Rgb,
    trousers: Rgb,
    skin: Rgb,
    hair: Rgb,
}

fn look(style: Style, person: usize) -> Look {
    match style {
        Style::Animation => Look {
            shirt: [70, 110, 190],
            trousers: [50, 50, 70],
            skin: [240, 200, 160],
            hair: [90, 60, 30],
        },
        Style::LiveAction => [
            Look {
                shirt: [200, 60, 60],
                trousers: [60, 60, 90],
                skin: [235, 195, 160],
                hair: [40, 30, 20],
            },
            Look {
                shirt: [60, 160, 90],
                trousers: [90, 70, 50],
                skin: [200, 150, 110],
                hair: [200, 160, 60],
            },
            Look {
                shirt: [230, 150, 40],
                trousers: [40, 40, 40],
                skin: [150, 100, 70],
                hair: [20, 20, 20],
            },
            Look {
                shirt: [140, 80, 170],
                trousers: [70, 90, 120],
                skin: [245, 210, 180],
                hair: [150, 70, 30],
            },
        ]
        .into_iter()
        .nth(person)
        .expect("four people"),
    }
}

fn figure(c: &mut Canvas, pose: &Pose, style: Style, person: usize, frame: u32) {
    let b = layout::body(pose);
    let l = look(style, person);
    let cx = b.x + b.w / 2.0;
    let head_r = b.w * 0.2;
    let head_cy = b.y + head_r * 1.1;
    let shoulder = b.y + 0.3 * b.h;
    let hip = b.y + 0.62 * b.h;
    let torso_w = b.w * 0.5;
    // Legs, torso, head and hair.
    let leg = b.w * 0.17;
    for side in [-1.0, 1.0] {
        c.rect(
            Rect {
                x: cx + side * torso_w * 0.28 - leg / 2.0,
                y: hip,
                w: leg,
                h: b.y + b.h - hip,
            },
            l.trousers,
        );
    }
    c.rect(
        Rect {
            x: cx - torso_w / 2.0,
            y: shoulder - 0.08 * b.h,
            w: torso_w,
            h: hip - shoulder + 0.08 * b.h,
        },
        l.shirt,
    );
    c.ellipse(cx, head_cy, head_r, head_r * 1.1, l.skin);
    c.ellipse(
        cx,
        head_cy - head_r * 0.6,
        head_r * 1.02,
        head_r * 0.55,
        l.hair,
    );
    // Eyes, and a mouth that opens and shuts while speaking.
    for side in [-1.0, 1.0] {
        c.ellipse(
            cx + side * head_r * 0.4,
            head_cy,
            head_r * 0.12,
            head_r * 0.12,
            [30, 30, 30],
        );
    }
    let open = pose.speaking && (frame / 4).is_multiple_of(2);
    c.ellipse(
        cx,
        head_cy + head_r * 0.55,
        head_r * 0.35,
        head_r * if open { 0.25 } else { 0.06 },
        [120, 30, 30],
    );
    let arm = b.w * 0.12;
    let towards_box = if pose.angle_deg < 0.0 { 1.0 } else { -1.0 };
    let centre = |r: Rect| (r.x + r.w / 2.0, r.y + r.h / 2.0);
    let hands = [
        (towards_box, pose.pointing, layout::right_hand(pose)),
        (-towards_box, pose.waving, layout::left_hand(pose)),
    ];
    for (side, raised, hand) in hands {
        let from = (cx + side * torso_w / 2.0, shoulder - 0.05 * b.h);
        let to = if raised {
            centre(hand)
        } else {
            (from.0 + side * arm * 0.6, hip)
        };
        c.line(from, to, arm, l.shirt);
        c.ellipse(to.0, to.1, arm * 0.75, arm * 0.75, l.skin);
    }
    if pose.speaking {
        let (bx, by) = (cx - towards_box * head_r * 2.6, b.y - head_r * 0.2);
        c.ellipse(bx, by, head_r * 1.4, head_r * 0.8, [255, 255, 255]);
        for i in -1..=1 {
            c.ellipse(
                bx + i as f32 * head_r * 0.45,
                by,
                head_r * 0.12,
                head_r * 0.12,
                [40, 40, 40],
            );
        }
    }
}

/// Writes frame `frame` into `px` (RGB, `width`×`height`).
pub fn frame(
    px: &mut [u8],
    width: usize,
    height: usize,
    style: Style,
    poses: &[Pose; 4],
    frame: u32,
) {
    let mut c = Canvas {
        px,
        width,
        height,
        sx: width as f32 / REF_W,
        sy: height as f32 / REF_H,
    };
    let (wall, floor): (Rgb, Rgb) = match style {
        Style::Animation => ([200, 225, 240], [150, 190, 120]),
        Style::LiveAction => ([225, 215, 200], [160, 140, 120]),
    };
    let horizon = 560.0;
    c.rect(
        Rect {
            x: 0.0,
            y: 0.0,
            w: REF_W,
            h: horizon,
        },
        wall,
    );
    c.rect(
        Rect {
            x: 0.0,
            y: horizon,
            w: REF_W,
            h: REF_H - horizon,
        },
        floor,
    );
    if style == Style::LiveAction {
        // Floorboards, so the two styles differ in more than the people.
        for i in 0..12 {
            let y = horizon + i as f32 * 45.0;
            c.rect(
                Rect {
                    x: 0.0,
                    y,
                    w: REF_W,
                    h: 3.0,
                },
                [140, 120, 100],
            );
        }
    }
    let bx = layout::BOX;
    c.rect(bx, [120, 80, 40]);
    c.rect(
        Rect {
            x: bx.x + 8.0,
            y: bx.y + 8.0,
            w: bx.w - 16.0,
            h: bx.h - 16.0,
        },
        [170, 120, 60],
    );
    // Far people first, so near ones stand in front.
    let mut order: Vec<usize> = (0..4).filter(|p| poses[*p].present).collect();
    order.sort_by(|a, b| poses[*b].distance_m.total_cmp(&poses[*a].distance_m));
    for p in order {
        figure(&mut c, &poses[p], style, p, frame);
    }
    counter(&mut c, frame);
}
