"""Neural-network building blocks shared by several parts (no part-specific logic here)."""

from swim.nn.resnet import BasicBlock, ResNet, WeightLoadReport, load_torchvision_weights, resnet18

__all__ = ["BasicBlock", "ResNet", "WeightLoadReport", "load_torchvision_weights", "resnet18"]
