"""EfficientNet-Lite0 features for inference on CPU with fused oneDNN convolutions, bit-identical to
the traced and frozen graph (torch.jit.freeze) that EfficientNetLite0Encoder ran before.

Why: the frozen graph runs every MBConv stage as convolution, then ReLU6 as a separate pass over
the activation, and pads every depthwise convolution's input into a new tensor first ("same"
padding as a ZeroPad2d); on 12 views those memory passes cost about as much as the convolutions.
Here each convolution is one oneDNN primitive (mkldnn._convolution_pointwise, the op that
torch.compile's CPU backend emits) with:
- the batch norm folded into its weight and bias with the formula of torch.jit.freeze's folding
  pass (rsqrt(var + eps); the same operations in the same order, so the same weights);
- ReLU6 as the primitive's post-op, and the MBConv skip addition as its binary post-op;
- symmetric "same" padding as the primitive's own padding (the asymmetric padding of the stride-2
  convolutions stays an explicit pad: the primitive op takes symmetric padding only);
- weights reordered once per input shape into oneDNN's blocked layout.
oneDNN computes each output as the frozen graph's convolution does (same kernel, same summation
order); the post-ops act on its float result, so the features are bit-identical (checked by
test_fast_inference). Where PyTorch's own dispatch would not pick oneDNN (a 1x1 convolution on a
batch under 16 with one thread, or a tiny single image), the convolution runs through the same
aten path as the frozen graph, so the result stays identical there too.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

_ONEDNN_CONV = getattr(getattr(torch.ops, "mkldnn", None), "_convolution_pointwise", None)


def fused_convolutions_available() -> bool:
    return _ONEDNN_CONV is not None and torch.backends.mkldnn.is_available() and torch.backends.mkldnn.enabled


def _fold_batch_norm(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """torch.jit.freeze's conv-bn folding (FoldFrozenConvBatchnorm): the same tensor operations."""
    w = conv.weight.detach()
    bias = conv.bias.detach() if conv.bias is not None else torch.zeros_like(bn.running_mean)
    bn_var_rsqrt = torch.rsqrt(bn.running_var + bn.eps)
    shape = [-1] + [1] * (w.dim() - 1)
    new_w = w * (bn.weight.detach() * bn_var_rsqrt).reshape(shape)
    new_b = (bias - bn.running_mean) * bn_var_rsqrt * bn.weight.detach() + bn.bias.detach()
    return new_w, new_b


class _FusedConv:
    """A "same"-padded convolution, its folded batch norm and optionally ReLU6."""

    def __init__(self, conv: nn.Conv2d, bn: nn.BatchNorm2d, relu6: bool):
        self.weight, self.bias = _fold_batch_norm(conv, bn)
        pad = getattr(conv, "static_padding", None)
        pads = tuple(pad.padding) if isinstance(pad, nn.ZeroPad2d) else (0, 0, 0, 0)
        self.same_pad = pads  # (left, right, top, bottom)
        # Symmetric padding goes into the primitive; asymmetric padding stays an explicit pad.
        self.explicit_pad = pads if (pads[0] != pads[1] or pads[2] != pads[3]) else None
        self.padding = [0, 0] if self.explicit_pad is not None else [pads[2], pads[0]]
        self.stride, self.dilation, self.groups = list(conv.stride), list(conv.dilation), conv.groups
        self.kernel = tuple(self.weight.shape[-2:])
        self.relu6 = relu6
        self._packed: dict[tuple, torch.Tensor] = {}

    def _aten_would_use_onednn(self, x: torch.Tensor) -> bool:
        """PyTorch's ConvParams::use_mkldnn (aten/native/Convolution.cpp) for the frozen graph's
        convolution: a float CPU input x after its explicit "same" padding."""
        n, c, h, w = x.shape
        numel = n * c * (h + self.same_pad[2] + self.same_pad[3]) * (w + self.same_pad[0] + self.same_pad[1])
        strided = any(s != 1 for s in self.stride)
        dilated = any(d != 1 for d in self.dilation)
        kh, kw = self.kernel
        if not (strided or dilated or n >= 16 or kw != 1 or kh != 1 or torch.get_num_threads() > 1):
            return False
        return self.groups > 1 or (kw > 3 and kh > 3) or n > 1 or numel > 20480

    def _packed_weight(self, shape: torch.Size) -> torch.Tensor:
        key = tuple(shape)
        w = self._packed.get(key)
        if w is None:
            if len(self._packed) >= 4:  # a handful of batch sizes in practice; bound the memory
                self._packed.clear()
            w = torch.ops.mkldnn._reorder_convolution_weight(self.weight, self.padding, self.stride,
                                                             self.dilation, self.groups, list(key))
            self._packed[key] = w
        return w

    def __call__(self, x: torch.Tensor, skip: torch.Tensor | None = None) -> torch.Tensor:
        """conv(x) [+ skip] [then ReLU6]; a skip is only ever added without an activation (MBConv)."""
        if not self._aten_would_use_onednn(x):
            # The frozen graph's own operators: its convolution does not run on oneDNN here.
            if any(self.same_pad):
                x = F.pad(x, self.same_pad)
            y = F.conv2d(x, self.weight, self.bias, self.stride, 0, self.dilation, self.groups)
            if self.relu6:
                y = F.hardtanh(y, 0.0, 6.0)
            return y if skip is None else y + skip
        if self.explicit_pad is not None:
            x = F.pad(x, self.explicit_pad)
        w = self._packed_weight(x.shape)
        if skip is not None:
            return _ONEDNN_CONV.binary(x, skip, w, self.bias, self.padding, self.stride, self.dilation,
                                       self.groups, "add", None, None, [], None)
        if self.relu6:
            return _ONEDNN_CONV(x, w, self.bias, self.padding, self.stride, self.dilation, self.groups,
                                "hardtanh", [0.0, 6.0], None)
        return _ONEDNN_CONV(x, w, self.bias, self.padding, self.stride, self.dilation, self.groups,
                            "none", [], None)


class FusedEfficientNetLite0:
    """net.extract_features(x).mean(dim=(2, 3)) of an efficientnet_lite_pytorch EfficientNet
    (lite variant: ReLU6, no squeeze-excitation) for float CPU input [N, 3, H, W] in
    channels_last, at the image size the net was built for. A snapshot of the (frozen) weights."""

    def __init__(self, net: nn.Module):
        if net.training:
            raise ValueError("the network must be in eval mode (running batch-norm statistics)")
        if net._global_params.relu_fn != "relu6":
            raise ValueError("only the lite variants (ReLU6, no squeeze-excitation) are supported")
        self.stem = _FusedConv(net._conv_stem, net._bn0, relu6=True)
        self.blocks = []
        for block in net._blocks:
            args = block._block_args
            if block.has_se:
                raise ValueError("squeeze-excitation blocks are not supported (not in the lite variants)")
            expand = _FusedConv(block._expand_conv, block._bn0, relu6=True) if args.expand_ratio != 1 else None
            depthwise = _FusedConv(block._depthwise_conv, block._bn1, relu6=True)
            project = _FusedConv(block._project_conv, block._bn2, relu6=False)
            stride = args.stride if isinstance(args.stride, int) else args.stride[0]
            skip = bool(args.id_skip and stride == 1 and args.input_filters == args.output_filters)
            self.blocks.append((expand, depthwise, project, skip))
        self.head = _FusedConv(net._conv_head, net._bn1, relu6=True)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        x = self.stem(x)
        for expand, depthwise, project, skip in self.blocks:
            y = depthwise(x if expand is None else expand(x))
            x = project(y, x if skip else None)
        return self.head(x).mean(dim=(2, 3))
