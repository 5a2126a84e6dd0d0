"""The offline pipeline over the C++ core: segmenting recordings, learning primitives from them (the HMMs), and
learning recordings into a knowledge base (runs)."""
