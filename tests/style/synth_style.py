import numpy as np

from rig2wave.domain import Character, Drawing, Framing, Mesh, Skeleton


def tiny_character(line_width_px=2.0, metres_per_px=0.01, line_color=(40, 30, 50)):
    sk = Skeleton(["hips"], [-1], [[0, 1, 0]])
    mesh = Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    img = np.full((8, 8, 3), 255, np.uint8)
    d = Drawing(img, np.ones((8, 8), bool), img, np.zeros((8, 8), bool), {},
                line_color=np.array(line_color, np.uint8), line_width_px=line_width_px)
    return Character(mesh, sk, np.zeros((3, 4), np.int32), np.tile([1.0, 0, 0, 0], (3, 1)).astype(np.float32),
                     img, img, Framing((8, 8), (4.0, 7.0), metres_per_px), None, d)
