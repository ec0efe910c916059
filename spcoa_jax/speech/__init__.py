"""Speech: the syllable inventory, the simulated recognizer, lattices (OpenFST text and binary,
HTK SLF, the authors' lattice folders), unsupervised word discovery (``lattice``, ``nbest1``,
``bos``) and PAR. Word discovery runs on the host in NumPy (docs/api.md says why)."""

# Imported at once, not on first use (spcoa_jax._exports): ``segment`` names a function and a
# submodule, and a lazy lookup would find the submodule the import system bound here.

from spcoa_jax.speech.corpus import Corpus, heard_corpus, transcript_corpus
from spcoa_jax.speech.lattice_folder import read_lattice_folder
from spcoa_jax.speech.par import name_par, par_batch
from spcoa_jax.speech.recognizer import recognize
from spcoa_jax.speech.segment import METHODS, Segmentation, segment

__all__ = ["Corpus", "METHODS", "Segmentation", "heard_corpus", "name_par", "par_batch",
           "read_lattice_folder", "recognize", "segment", "transcript_corpus"]
