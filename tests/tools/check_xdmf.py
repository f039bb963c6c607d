#!/usr/bin/python3
"""Checks that an XDMF sidecar is well-formed XML and that every HDF DataItem
it names exists in the HDF5 file with the dimensions it declares (h5py)."""
import os
import sys
import xml.etree.ElementTree as ET

import h5py


def main(path):
    root = ET.parse(path).getroot()
    assert root.tag == "Xdmf", "root element is not Xdmf"
    base = os.path.dirname(os.path.abspath(path))
    items = root.iter("DataItem")
    n = 0
    for item in items:
        assert item.get("Format") == "HDF", "a DataItem is not Format=HDF"
        fname, dset = item.text.strip().split(":", 1)
        dims = tuple(int(x) for x in item.get("Dimensions").split())
        with h5py.File(os.path.join(base, fname), "r") as f:
            assert dset in f, f"{fname} has no dataset {dset}"
            assert f[dset].shape == dims, f"{dset}: shape {f[dset].shape} != declared {dims}"
        n += 1
    grids = [g for g in root.iter("Grid") if g.get("GridType") == "Uniform"]
    for g in grids:
        assert g.find("Time") is not None, "a grid without Time"
        assert g.find("Topology").get("TopologyType") == "Polyvertex"
    print(f"ok: {n} data items in {len(grids)} grids")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
