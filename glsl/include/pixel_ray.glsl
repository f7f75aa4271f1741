// The camera ray through the centre of the current pixel, and exact
// ray-box and ray-plane distances. The ray setup passes take coverage and
// ordering from rasterization but positions and depths from these closed
// forms, so faces seen edge-on or passing through the eye (camera on a brick
// face) cannot write interpolation garbage.

// Unit direction and near-plane distance of the ray through pixel centre
// `frag` (framebuffer coordinates). Built from the camera basis, as the CPU
// reference does: un-projecting the near plane through the inverse
// view-projection in f32 would cancel catastrophically (eye and near point
// ~1e3 near distances from the origin, 1e-4 rad direction error).
void pixel_ray(vec2 frag, out vec3 dir, out float t_near) {
    vec2 ndc = frag / vec2(size.xy) * 2.0 - 1.0;
    dir = normalize(cam_forward.xyz + cam_right.xyz * ndc.x - cam_up.xyz * ndc.y);
    t_near = cam_forward.w / dot(dir, cam_forward.xyz);
}

// Entry and exit distances of the ray (eye, dir) through box [lo, hi].
vec2 ray_box(vec3 dir, vec3 lo, vec3 hi) {
    vec3 inv = 1.0 / dir;
    vec3 ta = (lo - eye.xyz) * inv;
    vec3 tb = (hi - eye.xyz) * inv;
    vec3 t0 = mix(min(ta, tb), vec3(-3.4e38), equal(dir, vec3(0.0)));
    vec3 t1 = mix(max(ta, tb), vec3(3.4e38), equal(dir, vec3(0.0)));
    return vec2(max(t0.x, max(t0.y, t0.z)), min(t1.x, min(t1.y, t1.z)));
}

// Distance along the ray (eye, dir) to the plane x[axis] = plane. Adjacent
// bricks share their face planes, so this is exact whichever brick's face
// the rasterizer attributed the pixel to; a plane through the eye gives 0.
float plane_distance(vec3 dir, int axis, float plane) {
    float d = dir[axis];
    float o = plane - eye[axis];
    return abs(d) > 1e-20 ? o / d : (abs(o) > 0.0 ? 3.4e38 : 0.0);
}

// Depth-buffer value of world point p.
float depth_of(vec3 p) {
    vec4 c = view_proj * vec4(p, 1.0);
    return clamp(c.z / c.w, 0.0, 1.0);
}


#include "clip.glsl"
