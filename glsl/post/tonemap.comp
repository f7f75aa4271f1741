#version 460
// variants: GEOMETRY
// Tone-map pass (lecture: "HDR Volume Rendering"): composites the HDR
// compositing buffer over the background, applies exposure and the tone-map
// operator (0 clamp, 1 Reinhard, 2 ACES fit [Narkowicz 2015]) and encodes
// sRGB into the 8-bit output image. With GEOMETRY it first blends the
// volume over the opaque geometry (lecture: "blending into the final
// image"): C = C_vol + (1 - a_vol) C_geom, written back to the compositing
// buffer so the HDR output holds the blended image.
layout(local_size_x = 8, local_size_y = 8) in;
#include "frame.glsl"
#ifdef GEOMETRY
layout(set = 2, binding = 0, rgba32f) uniform image2D compositing_buffer;
layout(set = 2, binding = 2, rgba32f) readonly uniform image2D geometry_color_image;
#else
layout(set = 2, binding = 0, rgba32f) readonly uniform image2D compositing_buffer;
#endif
layout(set = 2, binding = 1, rgba8) writeonly uniform image2D output_image;

vec3 srgb_encode(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

vec3 tonemap(vec3 c, uint op) {
    if (op == 1u) return c / (1.0 + c);
    if (op == 2u) return clamp((c * (2.51 * c + 0.03)) / (c * (2.43 * c + 0.59) + 0.14), 0.0, 1.0);
    return c;
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= size.x || px.y >= size.y) return;
    vec4 c = imageLoad(compositing_buffer, ivec2(px));
#ifdef GEOMETRY
    c += (1.0 - c.a) * imageLoad(geometry_color_image, ivec2(px));
    imageStore(compositing_buffer, ivec2(px), c);
#endif
    vec3 rgb = c.rgb + (1.0 - c.a) * background.rgb;
    float a = c.a + (1.0 - c.a) * background.a;
    rgb = tonemap(rgb * post.x, uint(post.y));
    imageStore(output_image, ivec2(px), vec4(srgb_encode(rgb), a));
}
