// Tri-cubic B-spline reconstruction [Sigg & Hadwiger 05]: value, gradient
// and Hessian, the GPU twin of src/volume/cubic.rs (voxel coordinates,
// voxel i centred at i; derivatives per voxel). Two constructions:
//
// - cubic_taps(x): the direct 64-tap tensor-product sum. The includer
//   defines CUBIC_TAP(i, j, k) -> float (integer voxel, clamped or inside
//   an apron) before including this file.
// - cubic_linear(x): the linear-fetch construction, built on trilinear
//   evaluations. The includer defines CUBIC_LIN(vec3 x) -> float (a
//   trilinear value at voxel coordinate x: a sampler's hardware filter or a
//   hand-filtered one). Per axis the four weights of one derivative order
//   pair up into two linear fetches whenever each pair has one sign
//   (value: all positive; first derivative: w0', w1' <= 0 <= w2', w3'):
//   g0 f(i-1) + ... = (w0+w1) L(i-1 + w1/(w0+w1)) + (w2+w3) L(i+1 + w3/(w2+w3)).
//   The second derivative's weights change sign, but
//   w'' . f = L(i-1+t) - 2 L(i+t) + L(i+1+t) (three linear fetches at the
//   fraction t). Value 8 trilinear fetches, gradient 24, mixed second
//   derivatives 24, pure ones 36: 92 in all for what 64 taps give.

struct Cubic {
    float value;
    vec3 g;
    mat3 h;  // column j: d/dx_j of the gradient
};

// Weights of taps i-1 .. i+2 at fraction t: value, first and second
// derivatives.
void cubic_weights(float t, out vec4 w0, out vec4 w1, out vec4 w2) {
    float t2 = t * t, t3 = t2 * t, s = 1.0 - t;
    w0 = vec4(s * s * s, 3.0 * t3 - 6.0 * t2 + 4.0, -3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0, t3) / 6.0;
    w1 = vec4(-0.5 * s * s, 1.5 * t2 - 2.0 * t, -1.5 * t2 + t + 0.5, 0.5 * t2);
    w2 = vec4(s, 3.0 * t - 2.0, 1.0 - 3.0 * t, t);
}

// Catmull-Rom weights of taps i-1 .. i+2 at fraction t (the interpolating
// cubic: third order, see src/volume/cubic.rs) and their derivatives.
void catmull_rom_weights(float t, out vec4 w0, out vec4 w1) {
    float t2 = t * t, t3 = t2 * t;
    w0 = 0.5 * vec4(-t3 + 2.0 * t2 - t, 3.0 * t3 - 5.0 * t2 + 2.0, -3.0 * t3 + 4.0 * t2 + t, t3 - t2);
    w1 = 0.5 * vec4(-3.0 * t2 + 4.0 * t - 1.0, 9.0 * t2 - 10.0 * t, -9.0 * t2 + 8.0 * t + 1.0, 3.0 * t2 - 2.0 * t);
}

#ifdef CUBIC_TAP
// The tri-cubic Catmull-Rom interpolant at voxel coordinate x: value, and
// gradient (per voxel) in g. 64 taps, the CPU twin's catmull_rom_at.
float catmull_rom_taps(vec3 x, out vec3 g) {
    vec3 f = floor(x);
    vec3 t = x - f;
    ivec3 i = ivec3(f) - 1;
    vec4 x0, x1, y0, y1, z0, z1;
    catmull_rom_weights(t.x, x0, x1);
    catmull_rom_weights(t.y, y0, y1);
    catmull_rom_weights(t.z, z0, z1);
    float v = 0.0;
    g = vec3(0.0);
    for (int c = 0; c < 4; c++) {
        float s00 = 0.0, s10 = 0.0, s01 = 0.0;
        for (int b = 0; b < 4; b++) {
            float r0 = 0.0, r1 = 0.0;
            for (int a = 0; a < 4; a++) {
                float f = CUBIC_TAP(i.x + a, i.y + b, i.z + c);
                r0 += f * x0[a];
                r1 += f * x1[a];
            }
            s00 += r0 * y0[b];
            s10 += r1 * y0[b];
            s01 += r0 * y1[b];
        }
        v += s00 * z0[c];
        g += vec3(s10 * z0[c], s01 * z0[c], s00 * z1[c]);
    }
    return v;
}

Cubic cubic_taps(vec3 x) {
    vec3 f = floor(x);
    vec3 t = x - f;
    ivec3 i = ivec3(f) - 1;
    vec4 x0, x1, x2, y0, y1, y2, z0, z1, z2;
    cubic_weights(t.x, x0, x1, x2);
    cubic_weights(t.y, y0, y1, y2);
    cubic_weights(t.z, z0, z1, z2);
    float v = 0.0;
    vec3 g = vec3(0.0);
    vec3 hd = vec3(0.0);  // xx, yy, zz
    vec3 hm = vec3(0.0);  // xy, xz, yz
    for (int c = 0; c < 4; c++) {
        // Partial sums over x and y for this z slice.
        float s00 = 0.0, s10 = 0.0, s01 = 0.0, s20 = 0.0, s02 = 0.0, s11 = 0.0;
        for (int b = 0; b < 4; b++) {
            float r0 = 0.0, r1 = 0.0, r2 = 0.0;
            for (int a = 0; a < 4; a++) {
                float f = CUBIC_TAP(i.x + a, i.y + b, i.z + c);
                r0 += f * x0[a];
                r1 += f * x1[a];
                r2 += f * x2[a];
            }
            s00 += r0 * y0[b];
            s10 += r1 * y0[b];
            s01 += r0 * y1[b];
            s20 += r2 * y0[b];
            s02 += r0 * y2[b];
            s11 += r1 * y1[b];
        }
        v += s00 * z0[c];
        g += vec3(s10 * z0[c], s01 * z0[c], s00 * z1[c]);
        hd += vec3(s20 * z0[c], s02 * z0[c], s00 * z2[c]);
        hm += vec3(s11 * z0[c], s10 * z1[c], s01 * z1[c]);
    }
    Cubic r;
    r.value = v;
    r.g = g;
    r.h = mat3(hd.x, hm.x, hm.y, hm.x, hd.y, hm.z, hm.y, hm.z, hd.z);
    return r;
}
#endif

#ifdef CUBIC_LIN
// Two linear fetches along one axis: weights (g0, g1) at positions (o0, o1).
void cubic_pair(vec4 w, float i, out vec2 g, out vec2 o) {
    g = vec2(w.x + w.y, w.z + w.w);
    o = vec2(i - 1.0 + w.y / g.x, i + 1.0 + w.w / g.y);
}

float cubic_sum8(vec2 gx, vec2 ox, vec2 gy, vec2 oy, vec2 gz, vec2 oz) {
    float s = 0.0;
    for (int c = 0; c < 2; c++)
        for (int b = 0; b < 2; b++)
            for (int a = 0; a < 2; a++)
                s += gx[a] * gy[b] * gz[c] * CUBIC_LIN(vec3(ox[a], oy[b], oz[c]));
    return s;
}

// Second derivative along axis `ax` (0, 1, 2): three fetches along it at
// i-1+t, i+t, i+1+t (weights 1, -2, 1), value pairs along the other two.
float cubic_second(int ax, vec3 x, vec2 gy, vec2 oy, vec2 gz, vec2 oz) {
    float s = 0.0;
    for (int d = -1; d <= 1; d++) {
        float w = d == 0 ? -2.0 : 1.0;
        for (int c = 0; c < 2; c++)
            for (int b = 0; b < 2; b++) {
                vec3 p = ax == 0 ? vec3(x.x + float(d), oy[b], oz[c])
                       : ax == 1 ? vec3(oy[b], x.y + float(d), oz[c])
                                 : vec3(oy[b], oz[c], x.z + float(d));
                s += w * gy[b] * gz[c] * CUBIC_LIN(p);
            }
    }
    return s;
}

Cubic cubic_linear(vec3 x) {
    vec3 f = floor(x);
    vec3 t = x - f;
    vec4 x0, x1, x2, y0, y1, y2, z0, z1, z2;
    cubic_weights(t.x, x0, x1, x2);
    cubic_weights(t.y, y0, y1, y2);
    cubic_weights(t.z, z0, z1, z2);
    vec2 gx0, ox0, gx1, ox1, gy0, oy0, gy1, oy1, gz0, oz0, gz1, oz1;
    cubic_pair(x0, f.x, gx0, ox0);
    cubic_pair(x1, f.x, gx1, ox1);
    cubic_pair(y0, f.y, gy0, oy0);
    cubic_pair(y1, f.y, gy1, oy1);
    cubic_pair(z0, f.z, gz0, oz0);
    cubic_pair(z1, f.z, gz1, oz1);
    Cubic r;
    r.value = cubic_sum8(gx0, ox0, gy0, oy0, gz0, oz0);
    r.g = vec3(cubic_sum8(gx1, ox1, gy0, oy0, gz0, oz0),
               cubic_sum8(gx0, ox0, gy1, oy1, gz0, oz0),
               cubic_sum8(gx0, ox0, gy0, oy0, gz1, oz1));
    float hxy = cubic_sum8(gx1, ox1, gy1, oy1, gz0, oz0);
    float hxz = cubic_sum8(gx1, ox1, gy0, oy0, gz1, oz1);
    float hyz = cubic_sum8(gx0, ox0, gy1, oy1, gz1, oz1);
    // x: the other axes (y, z); y: (x, z); z: (x, y), in that order.
    vec3 px = x;
    float hxx = cubic_second(0, px, gy0, oy0, gz0, oz0);
    float hyy = cubic_second(1, px, gx0, ox0, gz0, oz0);
    float hzz = cubic_second(2, px, gx0, ox0, gy0, oy0);
    r.h = mat3(hxx, hxy, hxz, hxy, hyy, hyz, hxz, hyz, hzz);
    return r;
}
#endif
