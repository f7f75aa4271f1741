// The clip state (src/model/clip.rs): up to 6 clip planes and a crop box
// in the frame uniforms. One function, taking any ray origin, so the ray
// setup, the ray caster and later the light passes (shadow rays) clip alike.
// The parameter interval of the ray o + t dir inside the clip region (crop
// box and clip planes; the CPU twin is ClipState::interval). Empty when
// x >= y; unbounded sides are +-3.4e38.
vec2 clip_interval(vec3 o, vec3 dir) {
    float t0 = -3.4e38, t1 = 3.4e38;
    if (clip_info.y != 0) {
        for (int a = 0; a < 3; a++) {
            if (dir[a] == 0.0) {
                if (o[a] < crop_min[a] || o[a] > crop_max[a]) return vec2(3.4e38, -3.4e38);
                continue;
            }
            float ta = (crop_min[a] - o[a]) / dir[a];
            float tb = (crop_max[a] - o[a]) / dir[a];
            t0 = max(t0, min(ta, tb));
            t1 = min(t1, max(ta, tb));
        }
    }
    for (int i = 0; i < clip_info.x; i++) {
        vec4 pl = clip_planes[i];
        float dn = dot(pl.xyz, dir);
        float s = dot(pl.xyz, o) + pl.w;
        if (dn > 0.0) {
            t0 = max(t0, -s / dn);
        } else if (dn < 0.0) {
            t1 = min(t1, -s / dn);
        } else if (s < 0.0) {
            return vec2(3.4e38, -3.4e38);
        }
    }
    return vec2(t0, t1);
}
