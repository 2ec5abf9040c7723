"""`hypercave export`: one projection or section of a 4D object written as OBJ or PLY."""

from __future__ import annotations

import argparse

HELP = "write one projection or section of a 4D object as OBJ or PLY"
ORDER = 70
#: --light: the walls' five light modes, "none" (= off) and "4d" (= specular, its older name).
LIGHTS = ("none", "off", "diffuse", "specular", "shadows", "3d", "4d")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the export options."""
    parser.add_argument("--object", required=True, metavar="NAME",
                        help="tesseract, 3-sphere, superquadric, gaussian, complex, timeseries, "
                             "steiner, flat-torus, knotted-sphere, or file:PATH")
    parser.add_argument("--param", action="append", default=[], metavar="K=V",
                        help="object parameter, repeatable (e.g. --param f=1/z --param cut=4; "
                             "steiner, flat-torus, knotted-sphere are tubes: --param radius=R, "
                             "radius=0 for the bare surface)")
    parser.add_argument("--mode", choices=("project", "slice"), default="project")
    parser.add_argument("--normal", metavar="A,B,C,D",
                        help="slicing normal (normalised first), default 0,0,0,1")
    parser.add_argument("--depth", type=float, default=0.0, metavar="E",
                        help="signed distance of the slice along the unit normal (default 0)")
    parser.add_argument("--eye", metavar="X,Y,Z,W", help="4D eye for projection, default 0,0,0,4")
    parser.add_argument("--orthographic", action="store_true", help="orthographic projection")
    parser.add_argument("--rotate", default="", metavar="PLANE=DEG,...",
                        help="4D rotations applied first, in order, e.g. xw=30,yz=10")
    detail = parser.add_mutually_exclusive_group()
    detail.add_argument("--resolution", type=int, metavar="N", help="mesh resolution")
    detail.add_argument("--max-error", type=float, metavar="E",
                        help="coarsest mesh whose geometric error is at most E")
    parser.add_argument("--exact", action="store_true",
                        help="slices: move the section's vertices onto the exact object, with "
                             "its exact normals (3-sphere, superquadric, gaussian, flat-torus "
                             "with radius > 0)")
    parser.add_argument("--light", choices=LIGHTS, default="none",
                        help="write a per-vertex intensity, as the walls' light modes: "
                             "diffuse (Hanson & Heng Eq. 3) or specular (Eq. 3 + 6; also '4d') "
                             "4D light before projecting / slicing; shadows: diffuse and the "
                             "object's 4D shadow (Eq. 2) as one more part; 3d: two-sided 3D "
                             "light on the 3D result; off or none: no light")
    parser.add_argument("--color", choices=("none", "cue", "depth"), default="none",
                        help="vertex colours: cue = the papers' (a slice by its depth, the "
                             "Gaussian graph by w, 1/z blue to yellow by x, else 4D depth), "
                             "depth = 4D depth (slice depth for a slice); brightness from "
                             "--light where it is on")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--light-dir", metavar="A,B,C,D",
                       help="direction toward a light at infinity (default 1,1,1,1; 3 numbers "
                            "for --light 3d)")
    where.add_argument("--light-pos", metavar="X,Y,Z,W", help="position of a point light")
    parser.add_argument("--diffuse", type=float, default=1.0, metavar="I0",
                        help="diffuse coefficient I_0 of Eq. 3 (default 1)")
    parser.add_argument("--specular", type=float, default=1.0, metavar="I1",
                        help="specular coefficient I_1 of Eq. 6 (default 1; --light specular, "
                             "4d and 3d)")
    parser.add_argument("--shininess", type=float, default=32.0, metavar="K",
                        help="specular exponent k of Eq. 6 (default 32)")
    parser.add_argument("--ambient", type=float, default=0.0, metavar="A",
                        help="ambient term added to every vertex (default 0: the intensity is "
                             "exactly Eq. 3 + Eq. 6)")
    parser.add_argument("-o", "--output", required=True, metavar="FILE",
                        help="out.obj or out.ply")


def run(args: argparse.Namespace) -> int:
    """Build, project or slice, write; 2 with a one-line message on bad input."""
    import sys

    from server.fourd.export import export_object, parse_vector, write_mesh_file
    from server.fourd.lighting import LightingParams
    from server.fourd.mesh import GeometryError

    try:
        params = {}
        for item in args.param:
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise GeometryError(f"--param {item!r} must look like K=V")
            params[key.strip()] = value.strip()
        light = None
        if args.light not in ("none", "off"):
            # diffuse and shadows: Eq. 3 alone; 3d: two-sided (a one-sided surface has no
            # outside, and the Steiner surface would show a black seam)
            light = LightingParams.from_cli(
                "3d" if args.light == "3d" else "4d", light_dir=args.light_dir,
                light_pos=args.light_pos,
                specular=0.0 if args.light in ("diffuse", "shadows") else args.specular,
                shininess=args.shininess, diffuse=args.diffuse, ambient=args.ambient,
                two_sided=args.light == "3d")
        elif args.light_dir or args.light_pos:
            raise GeometryError("--light-dir / --light-pos need a --light mode that lights")
        parts = export_object(
            args.object, params, args.mode,
            normal=parse_vector(args.normal, "--normal") if args.normal else None,
            depth=args.depth,
            eye=parse_vector(args.eye, "--eye") if args.eye else None,
            orthographic=args.orthographic, rotate=args.rotate,
            resolution=args.resolution, max_error=args.max_error, light=light,
            exact=args.exact, shadows=args.light == "shadows", color=args.color)
        written = write_mesh_file(args.output, parts)
    except (GeometryError, OSError) as exc:
        print(f"hypercave export: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.output}: {len(written.vertices)} vertices, {len(written.triangles)} "
          f"triangles, {len(written.lines)} lines, {len(written.points)} points")
    return 0
