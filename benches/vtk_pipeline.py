"""The VTK equivalent of `mcube RAW ... -o OUT.stl`: read the raw samples, run
vtkFlyingEdges3D at the iso value, write binary STL. Used by benches/compare.py; its
helpers serve the other VTK scripts here.

Usage: python benches/vtk_pipeline.py RAW X,Y,Z DTYPE SX,SY,SZ ISO OUT
"""

import sys

import numpy as np
import vtk
from vtk.util import numpy_support


def image_from_raw(raw, dims, dtype, spacing):
    """A vtkImageData over the samples of `raw` (numpy.fromfile, no copy), from the
    command-line forms X,Y,Z, i16|f32|u8|u16 and SX,SY,SZ. The array is kept on the image
    so it outlives the caller's frame."""
    data = np.fromfile(raw, dtype={"i16": "<i2", "f32": "<f4", "u8": "u1", "u16": "<u2"}[dtype])
    image = vtk.vtkImageData()
    image.SetDimensions(*[int(v) for v in dims.split(",")])
    image.SetSpacing(*[float(v) for v in spacing.split(",")])
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(data, deep=False))
    image.samples = data
    return image


def flying_edges(connect, iso):
    """vtkFlyingEdges3D at `iso` (no normals, gradients or scalars) on the image that
    `connect(filter)` attaches."""
    fe = vtk.vtkFlyingEdges3D()
    connect(fe)
    fe.SetValue(0, float(iso))
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    fe.ComputeScalarsOff()
    return fe


def write_stl(source, out):
    """The output of the filter `source`, written as binary STL to `out`."""
    writer = vtk.vtkSTLWriter()
    writer.SetInputConnection(source.GetOutputPort())
    writer.SetFileTypeToBinary()
    writer.SetFileName(out)
    writer.Write()


def contour_to_stl(connect, iso, out):
    """`flying_edges` on the image that `connect(filter)` attaches, written as binary STL."""
    write_stl(flying_edges(connect, iso), out)


if __name__ == "__main__":
    raw, dims, dtype, spacing, iso, out = sys.argv[1:7]
    image = image_from_raw(raw, dims, dtype, spacing)
    contour_to_stl(lambda fe: fe.SetInputData(image), iso, out)
