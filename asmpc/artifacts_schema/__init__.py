"""The versioned HDF5 contract between the offline compiler and the online runtime.

``layout`` names every group, dataset and attribute of schema v2 (documented in
``docs/artifact_schema.md``); ``seal`` is the header in the HDF5 user block (whole-file
SHA-256, optional Ed25519 signature) checked before HDF5 parses anything; ``io`` writes
artifacts atomically with a SHA-256 digest per dataset and reads them back, refusing
anything it cannot trust (:class:`ArtifactError`). Imports only the standard library,
numpy and h5py (``cryptography`` lazily, only when a key is used), so the runtime can use it.
"""

from asmpc.artifacts_schema.layout import SCHEMA_VERSION, FORMAT, DATASETS, ATTRIBUTES
from asmpc.artifacts_schema.io import Artifact, ArtifactError, write_artifact, read_artifact, dataset_digest
from asmpc.artifacts_schema.seal import seal_file, generate_key_pair

__all__ = ["SCHEMA_VERSION", "FORMAT", "DATASETS", "ATTRIBUTES", "Artifact", "ArtifactError",
           "write_artifact", "read_artifact", "dataset_digest", "seal_file", "generate_key_pair"]
