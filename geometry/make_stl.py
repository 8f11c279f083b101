"""Write the parametric Mi-Pro meshes as STL files and a picture of the assembled geometry.

Run:  python geometry/make_stl.py [--bowl-triangles N] [--impeller-triangles N]
Writes geometry/mipro_bowl.stl, geometry/mipro_impeller.stl (binary STL, metres) and
geometry/mipro_geometry.png next to this script, and prints the mesh-test reports.
"""
import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
try:
    from openmmdem.geometry import check_mesh, mipro_scene_meshes
except ImportError:   # running from a source checkout without installing
    sys.path.insert(0, os.path.join(HERE, os.pardir, "python"))
    from openmmdem.geometry import check_mesh, mipro_scene_meshes


def _draw(ax, mesh, **style):
    # Matplotlib's vertical axis is its third one; ours is y, so plot (x, z, y) in millimetres
    # (the z axis is drawn reversed below so that the picture is not a mirror image).
    tri = mesh.triangles[:, :, [0, 2, 1]] * 1e3
    ax.add_collection3d(Poly3DCollection(tri, **style))


def picture(bowl, impeller, path):
    """Two views of the assembled scene: the whole bowl, and the impeller close up."""
    fig = plt.figure(figsize=(12, 6))
    for k, (title, show_bowl, lim) in enumerate((("bowl + impeller", True, 38),
                                                  ("impeller (turns +x -> +z)", False, 34))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if show_bowl:
            _draw(ax, bowl, facecolor=(0.6, 0.75, 0.9, 0.12), edgecolor=(0.2, 0.3, 0.5, 0.35),
                  linewidths=0.4)
        _draw(ax, impeller, facecolor=(0.85, 0.45, 0.2, 0.9), edgecolor="k", linewidths=0.2)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(lim, -lim)
        ax.set_zlim(0, 66 if show_bowl else 2 * lim * 0.45)
        ax.set_box_aspect((1, 1, 66 / (2 * lim) if show_bowl else 0.45))
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_zlabel("y (mm, up)", labelpad=2)
        ax.view_init(elev=25 if show_bowl else 30, azim=-60)
        ax.set_title(f"{title}: {len(bowl.faces) if show_bowl else ''}"
                     f"{' + ' if show_bowl else ''}{len(impeller.faces)} triangles")
    fig.subplots_adjust(left=0.0, right=0.95, wspace=0.05)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bowl-triangles", type=int, default=428)
    parser.add_argument("--impeller-triangles", type=int, default=868)
    parser.add_argument("--out", default=HERE, help="output folder (default: next to this script)")
    args = parser.parse_args(argv)
    bowl, impeller = mipro_scene_meshes(args.bowl_triangles, args.impeller_triangles)
    for name, mesh in (("bowl", bowl), ("impeller", impeller)):
        print(check_mesh(mesh, name=name, require_closed=True))
        mesh.export(os.path.join(args.out, f"mipro_{name}.stl"))
    picture(bowl, impeller, os.path.join(args.out, "mipro_geometry.png"))
    print("wrote", ", ".join(f"mipro_{n}" for n in ("bowl.stl", "impeller.stl", "geometry.png")),
          "in", os.path.abspath(args.out))


if __name__ == "__main__":
    main()
