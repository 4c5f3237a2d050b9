"""One offscreen picture of meshes: scene, camera, lights, the process's OpenGL renderer, image files, font."""
