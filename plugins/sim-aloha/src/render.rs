//! RGB renders of the scene, so checkers and policies get real pixels: a top
//! view (`cam_high`) and one view per wrist. Each view is drawn on a small
//! canvas and scaled to the camera's resolution (nearest neighbour), so a frame
//! costs little more than its copy, and only an observation renders one.

use crate::world::Scene;

/// The canvases views are drawn on.
pub const HIGH: (u32, u32) = (64, 48);
pub const WRIST: (u32, u32) = (32, 24);

/// ALOHA's cameras: 640×480.
pub const DEFAULT_RESOLUTION: (u32, u32) = (640, 480);

/// A canvas of `from` pixels scaled to `to`, nearest neighbour.
pub fn scale(data: &[u8], from: (u32, u32), to: (u32, u32)) -> Vec<u8> {
    if from == to {
        return data.to_vec();
    }
    let (fw, fh) = (from.0 as usize, from.1 as usize);
    let (tw, th) = (to.0 as usize, to.1 as usize);
    let cols: Vec<usize> = (0..tw).map(|x| x * fw / tw).collect();
    let mut out = Vec::with_capacity(tw * th * 3);
    let mut scaled_row = Vec::with_capacity(tw * 3);
    let mut last_src = usize::MAX;
    for y in 0..th {
        let src = y * fh / th;
        // Consecutive output rows from one canvas row are copies of the first.
        if src != last_src {
            let row = &data[src * fw * 3..][..fw * 3];
            scaled_row.clear();
            for &x in &cols {
                scaled_row.extend_from_slice(&row[x * 3..x * 3 + 3]);
            }
            last_src = src;
        }
        out.extend_from_slice(&scaled_row);
    }
    out
}

type Rgb = [u8; 3];

const TABLE: Rgb = [150, 110, 70];
const JAR: Rgb = [185, 185, 195];
const LID: Rgb = [40, 40, 40];
const ON: Rgb = [0, 220, 0];
const OFF: Rgb = [200, 0, 0];
const ARM: Rgb = [230, 230, 230];
const SHAKER: Rgb = [120, 120, 130];
const GLASS: Rgb = [160, 220, 240];
const DRINK: Rgb = [240, 200, 60];

pub fn colour(item: &str) -> Rgb {
    match item {
        "strawberry" => [220, 30, 40],
        "banana" => [250, 220, 50],
        "kiwi" => [90, 170, 40],
        "tequila" => [235, 235, 200],
        "lime_juice" => [170, 230, 90],
        "orange_liqueur" => [250, 140, 20],
        _ => [255, 0, 255],
    }
}

struct Canvas {
    w: u32,
    h: u32,
    data: Vec<u8>,
}

impl Canvas {
    fn new((w, h): (u32, u32), fill: Rgb) -> Canvas {
        let data = fill
            .iter()
            .copied()
            .cycle()
            .take((w * h * 3) as usize)
            .collect();
        Canvas { w, h, data }
    }

    fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        for y in y0.max(0)..y1.min(self.h as i32) {
            for x in x0.max(0)..x1.min(self.w as i32) {
                let i = ((y as u32 * self.w + x as u32) * 3) as usize;
                self.data[i..i + 3].copy_from_slice(&c);
            }
        }
    }

    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i32).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let x = (x0 + t * (x1 - x0)).round() as i32;
            let y = (y0 + t * (y1 - y0)).round() as i32;
            self.rect(x, y, x + 1, y + 1, c);
        }
    }
}

/// Units of fruit as 3×3 squares, in rows of `per_row`, from (x, y).
fn dots(c: &mut Canvas, x: i32, y: i32, per_row: u32, items: &[(Rgb, u32)]) {
    let mut k = 0;
    for &(col, n) in items {
        for _ in 0..n {
            let (dx, dy) = ((k % per_row) as i32 * 4, (k / per_row) as i32 * 4);
            c.rect(x + dx, y + dy, x + dx + 3, y + dy + 3, col);
            k += 1;
        }
    }
}

/// The top view. `joints` are the 14 ALOHA joints (the arms are drawn from them).
pub fn high(scene: &Scene, joints: &[f64]) -> Vec<u8> {
    let mut c = Canvas::new(HIGH, TABLE);
    // Blender jar with its contents, the lid above it, the switch light beside it.
    c.rect(24, 6, 41, 27, JAR);
    let inside: Vec<(Rgb, u32)> = scene.blender.iter().map(|(k, &n)| (colour(k), n)).collect();
    dots(&mut c, 25, 8, 4, &inside);
    if scene.lid_closed {
        c.rect(23, 3, 42, 6, LID);
    }
    c.rect(43, 22, 46, 25, if scene.blender_on { ON } else { OFF });
    // Fruit on the table, one pile per kind.
    for (i, fruit) in crate::world::FRUITS.iter().enumerate() {
        dots(
            &mut c,
            4 + 20 * i as i32,
            34,
            4,
            &[(colour(fruit), scene.on_table(fruit))],
        );
    }
    // Bottles (height = what is left), the shaker, the glass.
    for (i, bottle) in crate::world::BOTTLES.iter().enumerate() {
        let left = scene.bottles.get(*bottle).copied().unwrap_or(0.0);
        let h = (left / 700.0 * 12.0).round() as i32;
        c.rect(
            2 + 4 * i as i32,
            20 - h,
            5 + 4 * i as i32,
            20,
            colour(bottle),
        );
    }
    c.rect(50, 6, 56, 16, SHAKER);
    if scene.shaker_closed {
        c.rect(49, 4, 57, 6, LID);
    }
    if scene.glass_on_table && !scene.served {
        c.rect(57, 8, 62, 16, GLASS);
        let fill = (scene.glass_ml / 90.0 * 8.0).round().clamp(0.0, 8.0) as i32;
        c.rect(57, 16 - fill, 62, 16, DRINK);
    }
    // The arms, from their bases at the front corners, pointed by the waist joint
    // and stretched by shoulder and elbow.
    for (arm, base_x) in [(0usize, 6.0), (1, 58.0)] {
        let j = &joints[arm * 7..arm * 7 + 7];
        let reach = 14.0 + 8.0 * (j[1] + 0.96).clamp(0.0, 2.0) + 4.0 * j[2].clamp(-1.0, 2.0);
        let end = (base_x + reach * j[0].sin(), 47.0 - reach * j[0].cos());
        c.line((base_x, 47.0), end, ARM);
        if let Some(item) = &scene.held[arm] {
            let (x, y) = (end.0.round() as i32, end.1.round() as i32);
            c.rect(x - 1, y - 1, x + 2, y + 2, colour(item));
        }
    }
    c.data
}

/// A wrist camera: the gripper's fingers (apart by its opening) and what it holds.
pub fn wrist(scene: &Scene, joints: &[f64], arm: usize) -> Vec<u8> {
    let mut c = Canvas::new(WRIST, TABLE);
    let opening = joints[arm * 7 + 6].clamp(0.0, 1.0);
    let gap = (4.0 + 16.0 * opening).round() as i32;
    let mid = 16;
    if let Some(item) = &scene.held[arm] {
        c.rect(mid - 4, 10, mid + 4, 18, colour(item));
    }
    c.rect(mid - gap / 2 - 3, 6, mid - gap / 2, 24, ARM);
    c.rect(mid + gap / 2, 6, mid + gap / 2 + 3, 24, ARM);
    c.data
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_canvas_scales_by_nearest_neighbour() {
        // Two pixels, red and blue, side by side, doubled each way.
        let canvas = [255, 0, 0, 0, 0, 255];
        let out = scale(&canvas, (2, 1), (4, 2));
        let row = [255, 0, 0, 255, 0, 0, 0, 0, 255, 0, 0, 255];
        assert_eq!(out, [row, row].concat());
        let frame = scale(
            &high(&Scene::kitchen(&Default::default()), &[0.0; 14]),
            HIGH,
            DEFAULT_RESOLUTION,
        );
        assert_eq!(frame.len(), 640 * 480 * 3);
    }
}
