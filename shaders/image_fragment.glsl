#version 450 core
// Shows the CPU rasterizer's image (uploaded rows top to bottom) exactly, pixel for pixel.
in vec2 v_uv;
uniform sampler2D u_image;
layout(location = 0) out vec4 o_colour;
void main() { o_colour = vec4(texelFetch(u_image, ivec2(gl_FragCoord.x, textureSize(u_image, 0).y - 1 - int(gl_FragCoord.y)), 0).rgb, 1.0); }
