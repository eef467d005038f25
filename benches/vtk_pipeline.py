"""The VTK equivalent of `mcube RAW ... -o OUT.stl`: read the raw samples, run
vtkFlyingEdges3D at the iso value, write binary STL. Used by benches/compare.py.

Usage: python benches/vtk_pipeline.py RAW X,Y,Z DTYPE SX,SY,SZ ISO OUT
"""

import sys

import numpy as np
import vtk
from vtk.util import numpy_support


def contour_to_stl(connect, iso, out):
    """vtkFlyingEdges3D at `iso` (no normals, gradients or scalars) on the image that
    `connect(filter)` attaches, written as binary STL to `out`."""
    fe = vtk.vtkFlyingEdges3D()
    connect(fe)
    fe.SetValue(0, float(iso))
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    fe.ComputeScalarsOff()
    writer = vtk.vtkSTLWriter()
    writer.SetInputConnection(fe.GetOutputPort())
    writer.SetFileTypeToBinary()
    writer.SetFileName(out)
    writer.Write()


if __name__ == "__main__":
    raw, dims, dtype, spacing, iso, out = sys.argv[1:7]
    dims = [int(v) for v in dims.split(",")]
    spacing = [float(v) for v in spacing.split(",")]
    data = np.fromfile(raw, dtype={"i16": "<i2", "f32": "<f4", "u8": "u1", "u16": "<u2"}[dtype])
    image = vtk.vtkImageData()
    image.SetDimensions(*dims)
    image.SetSpacing(*spacing)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(data, deep=False))
    contour_to_stl(lambda fe: fe.SetInputData(image), iso, out)
