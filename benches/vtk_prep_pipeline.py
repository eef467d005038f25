"""The VTK equivalent of `mcube RAW ... --smooth 20 --decimate 0.1 -o OUT.stl`: read the raw
samples, vtkFlyingEdges3D at the iso value, vtkWindowedSincPolyDataFilter (20 iterations,
pass band 0.1), vtkQuadricDecimation (target reduction 0.9), binary STL. Used by
benches/compare.py --prep. VTK reports no deviation figures; mcube's report carries them,
so the comparison favours VTK.

The smoothing does not normalise coordinates (benches/prep.py does): on its output with
NormalizeCoordinatesOn, vtkQuadricDecimation stops after removing under 0.5 % of the
triangles (VTK 9.7.2, the ct phantom and its first 64 slices alike), so the file would
not be a decimated mesh at all.

Usage: python benches/vtk_prep_pipeline.py RAW X,Y,Z DTYPE SX,SY,SZ ISO OUT
"""

import sys

import numpy as np
import vtk
from vtk.util import numpy_support

if __name__ == "__main__":
    raw, dims, dtype, spacing, iso, out = sys.argv[1:7]
    dims = [int(v) for v in dims.split(",")]
    spacing = [float(v) for v in spacing.split(",")]
    data = np.fromfile(raw, dtype={"i16": "<i2", "f32": "<f4", "u8": "u1", "u16": "<u2"}[dtype])
    image = vtk.vtkImageData()
    image.SetDimensions(*dims)
    image.SetSpacing(*spacing)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(data, deep=False))
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(image)
    fe.SetValue(0, float(iso))
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    fe.ComputeScalarsOff()
    smooth = vtk.vtkWindowedSincPolyDataFilter()
    smooth.SetInputConnection(fe.GetOutputPort())
    smooth.SetNumberOfIterations(20)
    smooth.SetPassBand(0.1)
    smooth.BoundarySmoothingOff()
    smooth.FeatureEdgeSmoothingOff()
    smooth.NonManifoldSmoothingOn()
    smooth.NormalizeCoordinatesOff()
    decimate = vtk.vtkQuadricDecimation()
    decimate.SetInputConnection(smooth.GetOutputPort())
    decimate.SetTargetReduction(0.9)
    writer = vtk.vtkSTLWriter()
    writer.SetInputConnection(decimate.GetOutputPort())
    writer.SetFileTypeToBinary()
    writer.SetFileName(out)
    writer.Write()
