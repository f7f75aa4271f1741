#version 460
// Deferred isosurface pipeline, curvature flow (lecture: "Visualizing
// Curvature Directions" [van Wijk 03, Laramee et al. 03]): one iteration
// of the two-way advection of a fixed noise along the chosen principal
// direction projected into screen space, from the history image
// flow_prev to flow_next (src/model/illustrate.rs CurvatureFlow, the CPU
// twin flow_iterate):
//   F'(x) = (1 - a) / (2m) sum_{k=1..m} (F(x + k L/m d) + F(x - k L/m d)) + a N(x)
// Bilinear taps; a texel without a hit (or outside the image) reads as
// F(x). RESET: the first iteration after the view
// changed reads the noise as its history (F_0 = N). Parameters: flow (x:
// 1 k1 direction, 2 k2 direction; y: a; z: L pixels).
layout(local_size_x = 8, local_size_y = 8) in;

#include "frame.glsl"

layout(constant_id = SPEC_RESET) const bool RESET = false;

layout(set = 2, binding = 0, rgba32f) readonly uniform image2D hit_image;
layout(set = 2, binding = 1, rgba32f) readonly uniform image2D normal_image;
layout(set = 2, binding = 2, rgba32f) readonly uniform image2D direction_image;
layout(set = 2, binding = 3, rgba32f) readonly uniform image2D flow_prev;
layout(set = 2, binding = 4, rgba32f) writeonly uniform image2D flow_next;

// White noise in [0, 1) (src/model/illustrate.rs flow_noise).
float flow_noise(uvec2 p) {
    uint v = p.x * 1973u + p.y * 9277u + 0x9e3779b9u;
    v = v * 747796405u + 2891336453u;
    v = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    v = (v >> 22u) ^ v;
    return float(v >> 8) * (1.0 / 16777216.0);
}

float history(ivec2 p) {
    return RESET ? flow_noise(uvec2(p)) : imageLoad(flow_prev, p).x;
}

// F of texel i, or `own` where it has no hit or lies outside the image.
float texel(ivec2 i, float own) {
    if (any(lessThan(i, ivec2(0))) || any(greaterThanEqual(i, ivec2(size.xy)))) return own;
    return imageLoad(hit_image, i).w == 0.0 ? own : history(i);
}

// F at continuous pixel position c, bilinear (texel's substitute keeps it
// continuous across a silhouette).
float tap(vec2 c, float own) {
    vec2 c0 = floor(c);
    vec2 f = c - c0;
    ivec2 i = ivec2(c0);
    float lo = mix(texel(i, own), texel(i + ivec2(1, 0), own), f.x);
    float hi = mix(texel(i + ivec2(0, 1), own), texel(i + ivec2(1, 1), own), f.x);
    return mix(lo, hi, f.y);
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    ivec2 ip = ivec2(px);
    vec4 hit = imageLoad(hit_image, ip);
    float n = flow_noise(px);
    if (hit.w == 0.0) {
        imageStore(flow_next, ip, vec4(n, 0.0, 0.0, 0.0));
        return;
    }
    vec4 nk = imageLoad(normal_image, ip);
    vec4 dk = imageLoad(direction_image, ip);
    vec3 e = flow.x == 2.0 ? cross(nk.xyz, dk.xyz) : dk.xyz;
    // The projection's derivative along e (screen_direction): pixels, y down.
    vec3 q = hit.xyz - eye.xyz;
    vec3 right = normalize(cam_right.xyz), up = normalize(cam_up.xyz);
    float tn = length(cam_up.xyz);
    float aspect = length(cam_right.xyz) / tn;
    float qr = dot(q, right), qu = dot(q, up), qf = dot(q, cam_forward.xyz);
    float er = dot(e, right), eu = dot(e, up), ef = dot(e, cam_forward.xyz);
    vec2 d = vec2((er * qf - qr * ef) / (qf * qf) / (tn * aspect) * 0.5 * float(size.x),
                  -(eu * qf - qu * ef) / (qf * qf) / tn * 0.5 * float(size.y));
    float l = length(d);
    float pix = 2.0 * tn * qf / float(size.y);
    d = l * pix > 1e-3 ? d / l : vec2(0.0);
    float own = history(ip);
    vec2 c = vec2(px);
    // m = ceil(L) taps a side, at most a pixel apart (flow_taps).
    int m = clamp(int(ceil(flow.z)), 1, 64);
    float sum = 0.0;
    for (int k = 1; k <= m; k++) {
        float s = float(k) * flow.z / float(m);
        sum += tap(c + s * d, own) + tap(c - s * d, own);
    }
    imageStore(flow_next, ip, vec4((1.0 - flow.y) * sum / float(2 * m) + flow.y * n, 0.0, 0.0, 0.0));
}
