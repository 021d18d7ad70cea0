"""The one home of box centre and size: numpy and torch give the same box, batches per cloud."""

import numpy as np
import torch

from o2o_core.geometry.boxes import box_center_and_size, box_centred


def test_box_of_a_cloud_is_the_midpoint_of_its_extremes_not_its_mean():
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [1.0, 2.0, 4.0]], np.float32)
    centre, size = box_center_and_size(pts)
    np.testing.assert_allclose(centre, [0.5, 1.0, 2.0])       # the mean would be [0.3, 0.5, 1.0]
    np.testing.assert_allclose(size, [1.0, 2.0, 4.0])
    assert centre.dtype == np.float32


def test_numpy_and_torch_batches_agree_cloud_by_cloud():
    rng = np.random.default_rng(0)
    batch = rng.normal(size=(3, 50, 3)).astype(np.float32) + np.array([[[1.0, -2.0, 3.0]]], np.float32)
    t_centre, t_size = box_center_and_size(torch.from_numpy(batch))
    assert isinstance(t_centre, torch.Tensor) and tuple(t_centre.shape) == (3, 3)
    for b in range(3):                                       # each cloud its own box
        centre, size = box_center_and_size(batch[b])
        np.testing.assert_array_equal(t_centre[b].numpy(), centre)
        np.testing.assert_array_equal(t_size[b].numpy(), size)


def test_box_centred_puts_each_box_centre_on_the_origin():
    batch = torch.tensor([[[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]], [[5.0, 1.0, 1.0], [7.0, 1.0, 3.0]]])
    centred = box_centred(batch)
    torch.testing.assert_close(box_center_and_size(centred)[0], torch.zeros(2, 3))
    np.testing.assert_allclose(box_centred(batch[1].numpy()), [[-1.0, 0.0, -1.0], [1.0, 0.0, 1.0]])
