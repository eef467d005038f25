"""The VTK equivalent of `mcube IN.nii.gz --iso ISO -o OUT.stl`: vtkNIFTIImageReader,
then vtkFlyingEdges3D and the binary STL writer as in vtk_pipeline.py. Used by
benches/compare.py.

Usage: python benches/vtk_nifti_pipeline.py IN.nii.gz ISO OUT
"""

import sys

import vtk

from vtk_pipeline import contour_to_stl

path, iso, out = sys.argv[1:4]
reader = vtk.vtkNIFTIImageReader()
reader.SetFileName(path)
contour_to_stl(lambda fe: fe.SetInputConnection(reader.GetOutputPort()), iso, out)
