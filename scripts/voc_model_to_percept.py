#!/usr/bin/python3
"""Convert a voc-release5 (Felzenszwalb/Girshick DPM) star-mixture model to
percept's part-model JSON, for `percept detect-parts --model OUT.json`.

Usage: voc_model_to_percept.py [options] IN.mat OUT.json

IN.mat holds a MATLAB struct `model` (voc-release5's *_final.mat): a start
symbol whose structural rules are the mixture components, each
[root, part, part, ...], the root and every part a non-terminal with one
deformation rule onto a terminal (a filter), or the terminal itself. Grammar
models (person_grammar_final.mat: model.type 'G', shared or optional parts,
parts of parts) are not star mixtures and are refused (exit 2).

What is converted:
  * filters: the block weights (h x w x 32, MATLAB column-major) as
    (row, column, feature); mirrored filters (.flip) get voc-release5's
    flipfeat (columns reversed, orientation/texture bins permuted);
  * anchors [ax ay ds]: ax, ay as they are (percept, voc-release5 and OpenCV
    share the convention), ds = 1 -> level_offset = interval, ds = 0 -> 0;
  * deformations: the def block [ax bx ay by], bx negated for mirrored rules;
  * bias: the sum of the offsets of the component's rules times
    model.features.bias;
  * box prediction (model.bboxpred, one linear map per component from the
    filters' centres to the box corners' shifts) as each component's
    box_regression;
  * location (octave) weights: loc_feat's three indicators - levels
    1..interval, interval+1..2 interval, the rest of voc-release5's pyramid -
    mapped onto percept's octaves (octave 0 = the part octave at twice the
    root resolution; with model.features.extra_octave, as for the INRIA
    model, octave 0 is the extra 4x octave, which percept then builds too:
    "extra_octave": true). Octave k takes weight k, the last one repeating,
    so percept's octaves are voc-release5's. --opencv-octaves drops the extra
    octave and the box prediction, to score as OpenCV's dpm import of the
    same model does.

Exit codes: 0 converted, 1 unreadable input / write failure, 2 usage error or
an unsupported (non star-mixture) model.
"""

import argparse
import json
import os
import sys
import tempfile

import numpy as np

HOG_DIMS = 32
# voc-release5's flipfeat permutation (0-based), the same as percept's FlipHog.
FLIP_PERM = np.array([10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 18, 17, 16, 15, 14, 13, 12, 11, 19,
                      27, 26, 25, 24, 23, 22, 21, 20, 30, 31, 28, 29, 32]) - 1
NUM_OCTAVES = 12  # octave_bias entries written (coarser octaves repeat the last weight)


class Unsupported(Exception):
    """The model is readable but not a star mixture percept can run."""


def as_list(x):
    """MATLAB struct arrays / cells squeezed by scipy: always a list."""
    if isinstance(x, np.ndarray):
        return list(x.ravel())
    return [x]


def ints(x):
    return [int(v) for v in np.atleast_1d(np.asarray(x)).ravel()]


def block_w(model, label):
    return np.asarray(as_list(model.blocks)[int(label) - 1].w, dtype=np.float64).ravel()


def rules_of(model, symbol):
    rules = as_list(model.rules)
    if symbol < 1 or symbol > len(rules):
        return []
    r = rules[symbol - 1]
    if isinstance(r, np.ndarray) and r.size == 0:
        return []
    return as_list(r)


def symbol_of(model, s):
    return as_list(model.symbols)[s - 1]


def filter_weights(model, fi):
    """Filter fi (1-based) as a (h, w, 32) array, mirrored when flagged."""
    f = as_list(model.filters)[fi - 1]
    h, w = ints(f.size)[:2]
    blk = as_list(model.blocks)[int(f.blocklabel) - 1]
    shape = ints(blk.shape)
    if len(shape) != 3 or shape[2] != HOG_DIMS or shape[:2] != [h, w]:
        raise Unsupported("filter %d has block shape %s, expected %dx%dx%d HOG weights"
                          % (fi, shape, h, w, HOG_DIMS))
    a = block_w(model, f.blocklabel).reshape((h, w, HOG_DIMS), order="F")
    if int(f.flip):
        a = a[:, ::-1, :][:, :, FLIP_PERM]
    return a


def filter_json(a):
    h, w, _ = a.shape
    return {"width": int(w), "height": int(h), "weights": [float(v) for v in a.reshape(-1)]}


def terminal_filter(model, s, what):
    sym = symbol_of(model, s)
    if str(sym.type) != "T":
        raise Unsupported("%s: symbol %d is not a terminal" % (what, s))
    return int(sym.filter)


def resolve(model, s, what):
    """A symbol of a component's rhs -> (filter index, D rule or None)."""
    sym = symbol_of(model, s)
    if str(sym.type) == "T":
        return int(sym.filter), None
    rs = rules_of(model, s)
    if len(rs) != 1:
        raise Unsupported("%s: non-terminal %d has %d rules (a grammar, not one deformation rule)"
                          % (what, s, len(rs)))
    r = rs[0]
    if str(r.type) != "D":
        raise Unsupported("%s: non-terminal %d expands by a '%s' rule, not a deformation rule "
                          "onto a filter (parts of parts are a grammar)" % (what, s, r.type))
    rhs = ints(r.rhs)
    if len(rhs) != 1:
        raise Unsupported("%s: deformation rule of symbol %d has %d right-hand symbols"
                          % (what, s, len(rhs)))
    return terminal_filter(model, rhs[0], what), r


def def_weights(model, r):
    d = getattr(r, "def")
    w = block_w(model, d.blocklabel).copy()
    if w.size != 4:
        raise Unsupported("deformation block %d has %d weights, expected 4" % (d.blocklabel, w.size))
    if int(getattr(d, "flip", 0)):
        w[1] = -w[1]
    return w


def loc_weights(model, r):
    loc = getattr(r, "loc", None)
    if loc is None:
        return np.zeros(3)
    w = block_w(model, loc.blocklabel)
    if w.size != 3:
        raise Unsupported("location block %d has %d weights, expected 3" % (loc.blocklabel, w.size))
    return w


def offset_weight(model, r):
    w = block_w(model, r.offset.blocklabel)
    return float(w[0]) if w.size else 0.0


def octave_bias(loc3, shift=0):
    """loc_feat weights per percept octave k (the pyramid's finest octave is
    0). `shift` moves the levels down by whole octaves (a part's rule sees its
    own, finer level: the root's octave minus one)."""
    out = []
    for k in range(NUM_OCTAVES):
        v = k - shift
        out.append(0.0 if v < 0 else float(loc3[min(v, 2)]))
    return out


def convert(path, args):
    import scipy.io
    try:
        mat = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as e:  # noqa: BLE001 - scipy raises many kinds
        raise IOError("%s: not a readable MATLAB .mat file: %s" % (path, e))
    if "model" not in mat:
        raise Unsupported("no variable 'model' (expected a voc-release5 model struct)")
    model = mat["model"]
    for field in ("filters", "rules", "symbols", "blocks", "start", "sbin", "interval", "features"):
        if not hasattr(model, field):
            raise Unsupported("the model struct has no '%s' field (not a voc-release5 model)" % field)
    mtype = str(getattr(model, "type", "M"))
    if mtype != "M":
        raise Unsupported("model.type is '%s' (%s), not 'M' (a mixture of star models)"
                          % (mtype, "a grammar model" if mtype == "G" else "unknown"))
    feats = model.features
    if int(getattr(feats, "dim", HOG_DIMS)) != HOG_DIMS:
        raise Unsupported("features have %d dimensions, expected %d" % (feats.dim, HOG_DIMS))
    bias_mult = float(getattr(feats, "bias", 10))
    extra_octave = bool(int(getattr(feats, "extra_octave", 0))) and not args.opencv_octaves
    interval = int(model.interval)
    if args.interval:
        interval = args.interval
    start = int(model.start)
    bboxpred = as_list(model.bboxpred) if hasattr(model, "bboxpred") else []
    bboxpred = [b for b in bboxpred if hasattr(b, "x1")]
    comps = []
    for ci, rule in enumerate(rules_of(model, start)):
        what = "component %d" % ci
        if str(rule.type) != "S":
            raise Unsupported("%s: the start symbol has a '%s' rule, expected structural ('S')"
                              % (what, rule.type))
        rhs = ints(rule.rhs)
        anchors = [ints(a) for a in as_list(rule.anchor)]
        if len(anchors) != len(rhs):
            raise Unsupported("%s: %d anchors for %d symbols" % (what, len(anchors), len(rhs)))
        if anchors[0] != [0, 0, 0]:
            raise Unsupported("%s: the root is anchored at %s, expected [0 0 0]" % (what, anchors[0]))
        bias = offset_weight(model, rule)
        ob = np.array(octave_bias(loc_weights(model, rule)))
        root_f, root_rule = resolve(model, rhs[0], what + " root")
        if root_rule is not None:
            dw = def_weights(model, root_rule)
            if min(dw[0], dw[2]) < 100:
                raise Unsupported("%s: the root is deformable (%s); percept's roots are rigid"
                                  % (what, list(dw)))
            bias += offset_weight(model, root_rule)
            ob += octave_bias(loc_weights(model, root_rule))
        root = filter_weights(model, root_f)
        parts = []
        for j in range(1, len(rhs)):
            pw = "%s part %d" % (what, j - 1)
            pf, pr = resolve(model, rhs[j], pw)
            ax, ay, ds = anchors[j][:3]
            if ds not in (0, 1):
                raise Unsupported("%s: anchor scale ds = %d; percept parts are at the root's "
                                  "resolution (0) or twice it (1)" % (pw, ds))
            if pr is None:
                raise Unsupported("%s: a rigid part (no deformation rule)" % pw)
            d = def_weights(model, pr)
            if not (d[0] > 0 and d[2] > 0):
                raise Unsupported("%s: deformation %s is not convex" % (pw, list(d)))
            bias += offset_weight(model, pr)
            ob += octave_bias(loc_weights(model, pr), shift=ds)
            parts.append({"name": "part %d" % (j - 1), "parent": -1, "anchor": [ax, ay],
                          "level_offset": interval if ds == 1 else 0,
                          "deformation": [float(v) for v in d],
                          "filter": filter_json(filter_weights(model, pf))})
        comp = {"name": "component %d" % ci, "bias": bias * bias_mult,
                "octave_bias": [float(v) for v in ob],
                "root": filter_json(root), "parts": parts}
        if bboxpred and not args.opencv_octaves:
            if ci >= len(bboxpred):
                raise Unsupported("%s: model.bboxpred has %d entries" % (what, len(bboxpred)))
            reg = {}
            for key in ("x1", "y1", "x2", "y2"):
                beta = np.asarray(getattr(bboxpred[ci], key), dtype=float).ravel()
                if beta.size != 2 * (len(parts) + 1) + 1:
                    raise Unsupported("%s: model.bboxpred{%d}.%s has %d coefficients, expected %d"
                                      % (what, ci + 1, key, beta.size, 2 * (len(parts) + 1) + 1))
                reg[key] = [float(v) for v in beta]
            comp["box_regression"] = reg
        comps.append(comp)
    if not comps:
        raise Unsupported("the start symbol %d has no rules" % start)
    name = str(getattr(model, "class", "")) or os.path.splitext(os.path.basename(path))[0]
    thresh = float(model.thresh) if args.threshold is None else args.threshold
    out = {"format": "percept-part-model", "version": 1, "name": name,
           "sbin": int(model.sbin), "interval": interval, "threshold": thresh,
           "components": comps}
    if extra_octave:
        out["extra_octave"] = True
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", help="voc-release5 model .mat (a struct 'model')")
    ap.add_argument("output", help="percept part-model JSON to write")
    ap.add_argument("--interval", type=int, default=0,
                    help="pyramid levels per octave (default: the model's)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="detection threshold (default: the model's model.thresh)")
    ap.add_argument("--opencv-octaves", action="store_true",
                    help="score as OpenCV's dpm import does: without voc-release5's extra 4x "
                         "octave and box prediction, octave k taking weight k")
    args = ap.parse_args()
    if args.interval < 0:
        print("voc_model_to_percept: --interval must be >= 1 (0 = the model's)", file=sys.stderr)
        return 2
    if not os.path.isfile(args.input):
        print("voc_model_to_percept: %s: no such file" % args.input, file=sys.stderr)
        return 2
    try:
        import scipy.io  # noqa: F401
    except ImportError:
        print("voc_model_to_percept: needs scipy (Debian: apt-get install python3-scipy)",
              file=sys.stderr)
        return 1
    try:
        out = convert(args.input, args)
    except Unsupported as e:
        print("voc_model_to_percept: %s: not a voc-release5 star-mixture model: %s"
              % (args.input, e), file=sys.stderr)
        return 2
    except (IOError, OSError) as e:
        print("voc_model_to_percept: %s" % e, file=sys.stderr)
        return 1
    d = os.path.dirname(os.path.abspath(args.output))
    try:
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".voc_model_", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(out, f)
            f.write("\n")
        os.replace(tmp, args.output)
    except OSError as e:
        print("voc_model_to_percept: %s: cannot write: %s" % (args.output, e), file=sys.stderr)
        return 1
    comps = out["components"]
    print("%s: %s, %d components (%s parts), sbin %d, interval %d, threshold %g -> %s"
          % (args.input, out["name"], len(comps), "/".join(str(len(c["parts"])) for c in comps),
             out["sbin"], out["interval"], out["threshold"], args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
