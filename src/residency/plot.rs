//! A small PNG line chart for the memory profile over a camera path:
//! pool occupancy per level (slots) and bytes uploaded per frame. Drawn with
//! the `image` crate and a built-in 3x5 pixel font (no font files needed).

use image::{Rgb, RgbImage};

/// 3x5 glyphs, rows top to bottom, 3 bits each (MSB = left column).
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '/' => [1, 1, 2, 4, 4],
        ':' => [0, 2, 0, 2, 0],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '%' => [5, 1, 2, 4, 5],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [7, 4, 4, 4, 7],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [7, 4, 5, 5, 7],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 7],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [7, 5, 5, 5, 7],
        'P' => [7, 5, 7, 4, 4],
        'Q' => [7, 5, 5, 7, 1],
        'R' => [6, 5, 6, 5, 5],
        'S' => [7, 4, 7, 1, 7],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        _ => [0; 5],
    }
}

fn text(img: &mut RgbImage, x: i32, y: i32, s: &str, scale: i32, color: Rgb<u8>) {
    let mut cx = x;
    for ch in s.chars() {
        let g = glyph(ch);
        for (r, bits) in g.iter().enumerate() {
            for c in 0..3 {
                if bits & (4 >> c) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(img, cx + c * scale + dx, y + r as i32 * scale + dy, color);
                        }
                    }
                }
            }
        }
        cx += 4 * scale;
    }
}

fn put(img: &mut RgbImage, x: i32, y: i32, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn line(img: &mut RgbImage, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb<u8>) {
    let n = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
    for i in 0..=n {
        let x = x0 + (x1 - x0) * i / n;
        let y = y0 + (y1 - y0) * i / n;
        put(img, x, y, c);
        put(img, x, y + 1, c);
    }
}

/// One panel of named series over the frame index.
pub struct Panel<'a> {
    pub title: &'a str,
    pub series: Vec<(&'a str, Vec<f64>)>,
    /// The x axis: its label and the values at the first and last sample
    /// (`None`: sample indices labelled "frame").
    pub x: Option<(&'a str, f64, f64)>,
}

const COLORS: [[u8; 3]; 8] = [
    [230, 90, 60],
    [70, 160, 230],
    [110, 200, 90],
    [230, 190, 60],
    [180, 100, 220],
    [60, 200, 200],
    [240, 240, 240],
    [150, 150, 150],
];

/// Draws the panels stacked vertically into a PNG at `path`.
pub fn plot_png(path: &std::path::Path, title: &str, panels: &[Panel]) -> image::ImageResult<()> {
    let (w, ph) = (900i32, 300i32);
    let h = 40 + ph * panels.len() as i32;
    let mut img = RgbImage::from_pixel(w as u32, h as u32, Rgb([24, 24, 28]));
    text(&mut img, 20, 12, title, 3, Rgb([240, 240, 240]));
    for (pi, p) in panels.iter().enumerate() {
        let top = 40 + pi as i32 * ph;
        let (x0, x1, y0, y1) = (80, w - 170, top + 30, top + ph - 40);
        text(&mut img, x0, top + 8, p.title, 2, Rgb([220, 220, 220]));
        let n = p.series.iter().map(|s| s.1.len()).max().unwrap_or(0).max(2);
        let ymax = p
            .series
            .iter()
            .flat_map(|s| s.1.iter().cloned())
            .fold(0.0f64, f64::max)
            .max(1e-9)
            * 1.1;
        let axis = Rgb([160, 160, 160]);
        line(&mut img, x0, y1, x1, y1, axis);
        line(&mut img, x0, y0, x0, y1, axis);
        for t in 0..=4 {
            let v = ymax * t as f64 / 4.0;
            let y = y1 - (y1 - y0) * t / 4;
            line(&mut img, x0 - 4, y, x0, y, axis);
            let label = if ymax >= 100.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.2}")
            };
            text(&mut img, 4, y - 5, &label, 2, axis);
        }
        for t in 0..=4 {
            let x = x0 + (x1 - x0) * t as i32 / 4;
            line(&mut img, x, y1, x, y1 + 4, axis);
            let label = match p.x {
                None => ((n - 1) * t / 4).to_string(),
                Some((_, a, b)) => {
                    let v = a + (b - a) * t as f64 / 4.0;
                    if v == v.round() && v.abs() < 1e6 {
                        format!("{v:.0}")
                    } else if v.abs() >= 1e4 || (v != 0.0 && v.abs() < 1e-2) {
                        format!("{v:.2e}").to_uppercase()
                    } else {
                        format!("{v:.2}")
                    }
                }
            };
            text(&mut img, x - 4, y1 + 8, &label, 2, axis);
        }
        let xl = p.x.map_or("FRAME", |x| x.0);
        text(&mut img, x1 - 6 * xl.len() as i32, y1 + 22, xl, 2, axis);
        for (si, (name, vals)) in p.series.iter().enumerate() {
            let c = Rgb(COLORS[si % COLORS.len()]);
            let px = |i: usize| x0 + ((x1 - x0) as f64 * i as f64 / (n - 1) as f64) as i32;
            let py = |v: f64| y1 - ((y1 - y0) as f64 * v / ymax) as i32;
            for i in 1..vals.len() {
                line(&mut img, px(i - 1), py(vals[i - 1]), px(i), py(vals[i]), c);
            }
            if vals.len() == 1 {
                line(&mut img, px(0) - 2, py(vals[0]), px(0) + 2, py(vals[0]), c);
            }
            let ly = y0 + 14 * si as i32;
            line(&mut img, x1 + 10, ly + 4, x1 + 24, ly + 4, c);
            text(&mut img, x1 + 30, ly, name, 2, c);
        }
    }
    img.save(path)
}
