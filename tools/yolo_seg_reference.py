#!/usr/bin/env python3
"""Reference decode of a YOLOv8 / YOLO11 segmentation ONNX export, in numpy, following
Ultralytics' `predict` step by step (letterbox, NMS, `process_mask(upsample=True)`,
`scale_boxes`, `scale_image`), for checking roadtwin's Rust decoder (tests/onnx.rs).

Independent of the Rust code on purpose: its own bilinear resizes (half-pixel centres, as
OpenCV's INTER_LINEAR and torch's `interpolate(align_corners=False)`), the two-step mask
resampling Ultralytics does (prototypes -> input size -> image), NMS as torchvision does it.

    python tools/yolo_seg_reference.py MODEL.onnx IMAGE.ppm OUT.json [--conf 0.25] [--iou 0.7]

IMAGE is a binary PPM (P6), so that both decoders see the same pixels whatever JPEG decoder
each has. OUT lists detections: class index, score, box x1 y1 x2 y2 in image pixels, and the
mask as row-major runs [[start, length], ...] over the image.
"""
import argparse
import json

import numpy as np
import onnxruntime as ort


def read_ppm(path):
    with open(path, "rb") as f:
        data = f.read()
    parts = []
    i = 0
    while len(parts) < 4:
        while data[i : i + 1].isspace():
            i += 1
        if data[i : i + 1] == b"#":
            while data[i : i + 1] != b"\n":
                i += 1
            continue
        j = i
        while not data[j : j + 1].isspace():
            j += 1
        parts.append(data[i:j])
        i = j
    i += 1
    assert parts[0] == b"P6" and parts[3] == b"255", "binary 8-bit PPM expected"
    w, h = int(parts[1]), int(parts[2])
    return np.frombuffer(data[i : i + w * h * 3], np.uint8).reshape(h, w, 3)


def resize_bilinear(img, out_h, out_w):
    """Bilinear resize with half-pixel centres, edges clamped (OpenCV INTER_LINEAR)."""
    in_h, in_w = img.shape[:2]
    ys = (np.arange(out_h) + 0.5) * in_h / out_h - 0.5
    xs = (np.arange(out_w) + 0.5) * in_w / out_w - 0.5
    ys = np.clip(ys, 0, in_h - 1)
    xs = np.clip(xs, 0, in_w - 1)
    y0 = np.floor(ys).astype(int)
    x0 = np.floor(xs).astype(int)
    y1 = np.minimum(y0 + 1, in_h - 1)
    x1 = np.minimum(x0 + 1, in_w - 1)
    ty = (ys - y0)[:, None]
    tx = (xs - x0)[None, :]
    if img.ndim == 3:
        ty = ty[..., None]
        tx = tx[..., None]
    f = img.astype(np.float64)
    top = f[y0][:, x0] * (1 - tx) + f[y0][:, x1] * tx
    bot = f[y1][:, x0] * (1 - tx) + f[y1][:, x1] * tx
    return top * (1 - ty) + bot * ty


def letterbox(img, new_h, new_w):
    h, w = img.shape[:2]
    r = min(new_h / h, new_w / w)
    nw, nh = int(round(w * r)), int(round(h * r))
    dw, dh = (new_w - nw) / 2, (new_h - nh) / 2
    top, left = int(round(dh - 0.1)), int(round(dw - 0.1))
    out = np.full((new_h, new_w, 3), 114, np.uint8)
    resized = img if (nh, nw) == (h, w) else np.clip(np.round(resize_bilinear(img, nh, nw)), 0, 255).astype(np.uint8)
    out[top : top + nh, left : left + nw] = resized
    return out, r, (left, top), (nh, nw)


def nms(boxes, scores, iou_thres):
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        xx1 = np.maximum(boxes[i, 0], boxes[rest, 0])
        yy1 = np.maximum(boxes[i, 1], boxes[rest, 1])
        xx2 = np.minimum(boxes[i, 2], boxes[rest, 2])
        yy2 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = np.clip(xx2 - xx1, 0, None) * np.clip(yy2 - yy1, 0, None)
        area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
        iou = inter / (area(boxes[i]) + area(boxes[rest]) - inter + 1e-9)
        order = rest[iou <= iou_thres]
    return np.array(keep, int)


def runs(mask):
    flat = mask.reshape(-1).astype(np.int8)
    d = np.diff(np.concatenate([[0], flat, [0]]))
    starts = np.nonzero(d == 1)[0]
    ends = np.nonzero(d == -1)[0]
    return [[int(s), int(e - s)] for s, e in zip(starts, ends)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("image")
    ap.add_argument("out")
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.7)
    ap.add_argument("--max-det", type=int, default=300)
    a = ap.parse_args()

    sess = ort.InferenceSession(a.model, providers=["CPUExecutionProvider"])
    names = eval(sess.get_modelmeta().custom_metadata_map["names"])  # Ultralytics writes a dict literal
    nc = len(names)
    _, _, in_h, in_w = sess.get_inputs()[0].shape
    img = read_ppm(a.image)
    h0, w0 = img.shape[:2]
    lb, gain, (left, top), (nh, nw) = letterbox(img, in_h, in_w)
    x = lb.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
    out0, out1 = sess.run(None, {sess.get_inputs()[0].name: x})
    pred = out0[0].T  # (N, 4 + nc + nm)
    scores_all = pred[:, 4 : 4 + nc]
    cls = scores_all.argmax(1)
    conf = scores_all.max(1)
    sel = conf > a.conf
    pred, cls, conf = pred[sel], cls[sel], conf[sel]
    xywh = pred[:, :4]
    boxes = np.stack(
        [xywh[:, 0] - xywh[:, 2] / 2, xywh[:, 1] - xywh[:, 3] / 2, xywh[:, 0] + xywh[:, 2] / 2, xywh[:, 1] + xywh[:, 3] / 2], 1
    )
    # Class-aware NMS by offsetting boxes per class (Ultralytics' trick).
    offset = cls[:, None].astype(np.float64) * 7680.0
    keep = nms(boxes + offset, conf, a.iou)[: a.max_det]
    boxes, conf, cls, coef = boxes[keep], conf[keep], cls[keep], pred[keep, 4 + nc :]

    protos = out1[0]  # (nm, ph, pw)
    nm, ph, pw = protos.shape
    logits = (coef @ protos.reshape(nm, -1)).reshape(-1, ph, pw)
    dets = []
    for k in range(len(keep)):
        # process_mask(upsample=True): crop on the prototype grid, upsample, > 0.
        up = resize_bilinear(logits[k], in_h, in_w)
        x1, y1, x2, y2 = boxes[k]
        c = np.arange(in_w)[None, :]
        r = np.arange(in_h)[:, None]
        crop = (c >= x1) & (c < x2) & (r >= y1) & (r < y2)
        m_in = ((up > 0) & crop).astype(np.float64)
        # scale_image: drop the padding, resize to the image, > 0.5.
        m_in = m_in[top : top + nh, left : left + nw]
        m = resize_bilinear(m_in, h0, w0) > 0.5
        # scale_boxes: undo padding and gain, clip.
        b = np.array([(x1 - left) / gain, (y1 - top) / gain, (x2 - left) / gain, (y2 - top) / gain])
        b[[0, 2]] = b[[0, 2]].clip(0, w0)
        b[[1, 3]] = b[[1, 3]].clip(0, h0)
        dets.append(
            {
                "class_index": int(cls[k]),
                "name": names[int(cls[k])],
                "score": float(conf[k]),
                "box": [float(v) for v in b],
                "runs": runs(m),
            }
        )
    with open(a.out, "w") as f:
        json.dump({"width": w0, "height": h0, "detections": dets}, f)


if __name__ == "__main__":
    main()
