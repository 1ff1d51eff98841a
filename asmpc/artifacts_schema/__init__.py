"""The versioned HDF5 contract between the offline compiler and the online runtime.

``layout`` names every group, dataset and attribute of schema v1 (documented in
``docs/artifact_schema.md``); ``io`` writes artifacts atomically with a SHA-256 digest per
dataset and reads them back, refusing anything it cannot trust (:class:`ArtifactError`).
Imports only the standard library, numpy and h5py, so the runtime can use it.
"""

from asmpc.artifacts_schema.layout import SCHEMA_VERSION, FORMAT, DATASETS, ATTRIBUTES
from asmpc.artifacts_schema.io import Artifact, ArtifactError, write_artifact, read_artifact, dataset_digest

__all__ = ["SCHEMA_VERSION", "FORMAT", "DATASETS", "ATTRIBUTES", "Artifact", "ArtifactError",
           "write_artifact", "read_artifact", "dataset_digest"]
