"""primctl's public Python API (docs/api.md): the segmenter, learning, knowledge bases and HMMs, each a thin
layer over the command line's code and the C++ core. `import primctl` gives these names."""

from primctl.api.hmm import GaussianHMM, NotFittedError
from primctl.api.learning import KnowledgeBase, Learned, learn
from primctl.api.segmentation import Segmenter

__all__ = ["GaussianHMM", "KnowledgeBase", "Learned", "NotFittedError", "Segmenter", "learn"]
