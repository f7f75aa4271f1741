// The camera ray through the centre of the current pixel, and exact
// ray-box and ray-plane distances. The ray setup passes take coverage and
// ordering from rasterization but positions and depths from these closed
// forms, so faces seen edge-on or passing through the eye (camera on a brick
// face) cannot write interpolation garbage.

// The ray through pixel centre `frag` (framebuffer coordinates), as the
// line o + t dir. Built from the camera basis, as the CPU reference does:
// un-projecting the near plane through the inverse view-projection in f32
// would cancel catastrophically (eye and near point ~1e3 near distances
// from the origin, 1e-4 rad direction error).
//
// The origin o is not the eye but the ray's crossing of the anchor plane
// (through the volume's centre, perpendicular to the view direction;
// `ray_anchor`, src/render/uniforms.rs), so every ray parameter t is
// measured from a point next to the volume: with the eye D away, positions
// eye + dir t_eye carry a rounding error of ~D 2^-24 (cracks along brick
// seams for a far camera), o + dir t only ~|o| 2^-24. o is formed without
// cancellation: with v = forward + off (off = right x - up y, orthogonal to
// forward), o = eye + v d = (eye + forward d) + off d, and eye + forward d
// (the eye's foot on the plane) comes from the CPU in f64.
struct Ray {
    vec3 o;       // the crossing of the anchor plane (world)
    vec3 dir;     // unit direction
    float t_o;    // eye distance of o (the eye is at t = -t_o)
    float t_near; // the near plane's parameter (relative to o)
    float t_far;  // the far plane's parameter (relative to o)
};

Ray pixel_ray(vec2 frag) {
    vec2 ndc = frag / vec2(size.xy) * 2.0 - 1.0;
    vec3 off = cam_right.xyz * ndc.x - cam_up.xyz * ndc.y;
    float len = length(cam_forward.xyz + off);
    Ray r;
    r.dir = (cam_forward.xyz + off) / len;
    r.o = ray_anchor.xyz + off * ray_anchor.w;
    r.t_o = ray_anchor.w * len;
    // Eye distance near / dot(dir, forward) = near len, less t_o.
    r.t_near = (cam_forward.w - ray_anchor.w) * len;
    r.t_far = (cam_right.w - ray_anchor.w) * len;
    return r;
}

// Entry and exit parameters of ray r through box [lo, hi].
vec2 ray_box(Ray r, vec3 lo, vec3 hi) {
    vec3 inv = 1.0 / r.dir;
    vec3 ta = (lo - r.o) * inv;
    vec3 tb = (hi - r.o) * inv;
    vec3 t0 = mix(min(ta, tb), vec3(-3.4e38), equal(r.dir, vec3(0.0)));
    vec3 t1 = mix(max(ta, tb), vec3(3.4e38), equal(r.dir, vec3(0.0)));
    return vec2(max(t0.x, max(t0.y, t0.z)), min(t1.x, min(t1.y, t1.z)));
}

// Parameter along ray r of the plane x[axis] = plane. Adjacent bricks share
// their face planes, so this is exact whichever brick's face the rasterizer
// attributed the pixel to. A ray parallel to the plane meets it nowhere,
// unless it lies in it (o on the plane to within o's rounding: the plane
// passes through the eye, camera on a brick face), where the face counts
// as at the eye.
float plane_distance(Ray r, int axis, float plane) {
    float d = r.dir[axis];
    float e = plane - r.o[axis];
    if (abs(d) > 1e-20) return e / d;
    return abs(e) > 4.0e-7 * max(abs(plane), abs(r.o[axis])) ? 3.4e38 : -r.t_o;
}

// Depth that orders faces along one pixel ray by their parameter t: linear
// in t over [-R, R] onto [0.75, 0.25] (reversed: nearer is larger; strictly
// inside the clears 0 and 1), so it resolves ~2^-22 R (R: the volume box's
// depth along the rays, face_order), where rasterized depth resolves
// ~2^-24 of the eye distance. Only the ray setup's own depth tests compare
// it; t is clamped to the near plane (fragments behind it come only from
// rounding at the rasterizer's near clip).
float face_depth(Ray r, float t) {
    return clamp(0.5 - face_order.x * max(t, r.t_near), 0.0, 1.0);
}

// Depth-buffer value of world point p.
float depth_of(vec3 p) {
    vec4 c = view_proj * vec4(p, 1.0);
    return clamp(c.z / c.w, 0.0, 1.0);
}


#include "clip.glsl"
