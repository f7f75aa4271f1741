#version 460
// Ray start position image: world position of the rasterized face, w = 1.
layout(location = 0) in vec3 world_pos;
layout(location = 0) out vec4 ray_start;
void main() {
    ray_start = vec4(world_pos, 1.0);
}
