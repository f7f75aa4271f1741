//! The 8-bit output of a frame on the CPU: the twin of
//! `glsl/post/tonemap.comp` (composite over the background, exposure, the
//! tone-map operator, sRGB encoding). A test compares the GPU's 8-bit image
//! with this applied to the GPU's own HDR buffer.

use super::ToneMap;

/// sRGB encoding of a linear value, clamped to [0, 1].
pub fn srgb_encode(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c < 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The tone-map operator on one linear channel.
pub fn tonemap(c: f64, op: ToneMap) -> f64 {
    match op {
        ToneMap::Clamp => c,
        ToneMap::Reinhard => c / (1.0 + c),
        // ACES fit [Narkowicz 2015].
        ToneMap::Aces => ((c * (2.51 * c + 0.03)) / (c * (2.43 * c + 0.59) + 0.14)).clamp(0.0, 1.0),
    }
}

/// The 8-bit RGBA of an HDR compositing-buffer pixel (associated colour
/// and alpha) over `background`.
pub fn ldr_pixel(hdr: [f32; 4], background: [f64; 4], exposure: f64, op: ToneMap) -> [u8; 4] {
    let a = hdr[3] as f64;
    let t = 1.0 - a;
    let q = |x: f64| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
    let rgb: Vec<u8> = (0..3)
        .map(|k| {
            let c = hdr[k] as f64 + t * background[k];
            q(srgb_encode(tonemap(c * exposure, op)))
        })
        .collect();
    [rgb[0], rgb[1], rgb[2], q(a + t * background[3])]
}
