#version 460
// Occlusion culling, step 2: brick boxes against the opaque depth; the
// occlusion query of each box counts its samples in front of it.
void main() {}
