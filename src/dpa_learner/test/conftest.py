"""The learner's tests run on one torch thread: fast on small machines, and reproducible."""

import torch

torch.set_num_threads(1)
