"""Open a warp-mas OpenVDB file in Blender as a volume lit by warp-mas's own light.

    blender --python docs/blender/load_vdb.py -- out/room3d.vdb            # interactive
    blender -b --python docs/blender/load_vdb.py -- out/room3d.vdb out/room3d_blender.png

The ``density`` grid drives the volume's extinction; its emission is the ``shading`` grid times
the density, so the medium shows the light warp-mas computed arriving at each voxel (an
emission stand-in for single scattering with albedo 1) while empty voxels stay dark. With a
second argument the script adds a camera in front of the volume and renders a still with
Cycles. Tested with Blender 3.4.
"""

import math
import sys

import bpy


def warp_mas_material(name: str = "warp-mas") -> bpy.types.Material:
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    output = nodes.new("ShaderNodeOutputMaterial")
    volume = nodes.new("ShaderNodeVolumePrincipled")
    shading = nodes.new("ShaderNodeAttribute")
    shading.attribute_name = "shading"
    density = nodes.new("ShaderNodeAttribute")
    density.attribute_name = "density"
    volume.inputs["Density Attribute"].default_value = "density"
    volume.inputs["Density"].default_value = 1.0
    volume.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)  # no scattering of Blender's own lights
    links.new(shading.outputs["Color"], volume.inputs["Emission Color"])
    links.new(density.outputs["Fac"], volume.inputs["Emission Strength"])
    links.new(volume.outputs["Volume"], output.inputs["Volume"])
    return material


def load(path: str) -> bpy.types.Object:
    bpy.ops.object.volume_import(filepath=path)
    obj = bpy.context.active_object
    obj.data.grids.load()
    obj.data.materials.append(warp_mas_material())
    return obj


def render(obj: bpy.types.Object, out: str, size: int = 256, samples: int = 16) -> None:
    scene = bpy.context.scene
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    lo, hi = obj.bound_box[0], obj.bound_box[6]
    centre = [(a + b) / 2 for a, b in zip(lo, hi)]
    width = max(hi[0] - lo[0], hi[2] - lo[2])
    camera.location = (centre[0], lo[1] - 1.5 * width, centre[2] + 0.2 * width)   # in front, looking along +y
    camera.rotation_euler = (math.radians(85), 0.0, 0.0)
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if not args:
        raise SystemExit("usage: blender --python docs/blender/load_vdb.py -- FILE.vdb [OUT.png]")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    volume_object = load(args[0])
    print("warp-mas grids:", sorted(g.name for g in volume_object.data.grids))
    if len(args) > 1:
        render(volume_object, args[1])
