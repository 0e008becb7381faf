import json, math, sys
name=sys.argv[1]; log=json.load(open(f"log3_{name}.json"))
DT=0.1; TAU=0.5; ALPHA=DT/(TAU+DT); OMA=1-ALPHA
ACCEL=2.5; DECEL=9.0; VLIM=40.0; VMAXT=50.0; L=4.0; MG=1.5
C1,XI,WN=0.5,1.0,0.2
a1=1-C1; a2=C1; a3=-(2*XI-C1*(XI+math.sqrt(XI*XI-1)))*WN; a4=-(XI+math.sqrt(XI*XI-1))*WN*C1; a5=-WN*WN
PH,PKP,PKD=0.5,0.2,0.7
KP,CCA,CCD=1.0,1.5,1.5
Kmat=[[0]*8,[460]+[0]*7,[80,860]+[0]*6,[80,0,860]+[0]*5]
Lmat=[[0]*8,[1]+[0]*7,[1,1]+[0]*6,[1,0,1]+[0]*5]
B=1800.0; H=0.8
ids=["v0","v1","v2","v3"]
par={v:dict(ccds=40.0,fa=(0,0.0)) for v in ids}; par["v0"]["ccds"]=25.0
events=[(10.0,"v0","ccds",15),(25.0,"v0","ccfa","1:-3"),(28.0,"v0","ccfa","0:0"),(28.0,"v0","ccds",28)]
def apply_events(tt):
    for (te,v,key,val) in events:
        if abs(tt-te)<1e-9:
            if key=="ccds": par[v]["ccds"]=float(val)
            if key=="ccfa": f,a=val.split(":"); par[v]["fa"]=(int(f),float(a))
sgn=lambda x:(x>0)-(x<0)
def parse(s):
    s,a,u,x,y,tm,vx,vy,ang=[float(z) for z in s.split(":")]; return dict(s=s,a=a,u=u,x=x,y=y,tm=tm,vx=vx,vy=vy)
def step(S,uprev,lmv,bea,tt,exact2d):
    out={};unew={}
    now=(int(round(tt*1000))+100)/1000.0
    for i,vid in enumerate(ids):
        x,v,a=S[vid]; p=par[vid]
        gap=float('inf') if i==0 else S[ids[i-1]][0]-L-x-MG
        if p["fa"][0]: uc=p["fa"][1]
        elif vid=="v0": uc=min(CCA,max(-CCD,-KP*(v-p["ccds"])))
        elif name=="beacons" and vid=="v1":
            f=bea["v0"]; l=bea["v0"]
            uc=a1*f["u"]+a2*l["u"]+a3*(v-f["s"])+a4*(v-l["s"])+a5*(-gap+5.0)
        elif name=="beacons" and vid=="v2":   # ccup=1, ccca=0
            f=bea["v1"]; l=bea["v0"]
            ps=f["s"]+(now-f["tm"])*f["a"]; ls=l["s"]+(now-l["tm"])*l["a"]
            uc=a1*f["a"]+a2*l["a"]+a3*(v-ps)+a4*(v-ls)+a5*(-gap+5.0)
        elif name=="beacons" and vid=="v3":   # PLOEG: predSpeed from SUMO, predAcc = beacon u
            vp=S["v2"][1]
            uc=uprev["v3"]+(1/PH*(-uprev["v3"]+PKP*(gap-(2+PH*v))+PKD*(vp-v-PH*a)+bea["v2"]["u"]))*DT
        else:  # consensus, index i
            ex=exact2d[vid][0]+v*DT   # ego position predicted with velocity vector
            veh={j:bea[ids[j]] for j in range(4) if j!=i}
            spd0=veh[0]["s"]
            def dij(j):
                lo,hi=(j,i-1) if j<i else (i,j-1)
                d=0.0
                for k in range(lo,hi+1): d+=H*spd0+4.0+15
                return d if j<i else -d
            se=-B*(v-spd0); di=0.0; des=0.0; act=0.0
            for j in range(4):
                if j==i: continue
                di+=Lmat[i][j]; des-=Kmat[i][j]*Lmat[i][j]*dij(j)
            des=des/di
            for j in range(4):
                if j==i: continue
                o=veh[j]; dt=now-o["tm"]; ox=o["x"]+dt*o["vx"]; oy=o["y"]+dt*o["vy"]
                dist=math.hypot(ex-ox, exact2d[vid][1]-oy)*sgn(j-i)
                act-=Kmat[i][j]*Lmat[i][j]*dist
            act=act/di
            uc=(se+des+act)/1000
        vv=max(0.0,v+uc*DT)
        lm=max(lmv[vid],max(v-DECEL*DT,0.0))
        vPos=min(v+ACCEL*DT,lm,vv)
        u=(vPos-v)/DT
        ae=min(ACCEL,max(-DECEL,ALPHA*u+OMA*a))
        vn=max(0.0,v+ae*DT); out[vid]=(x+vn*DT,vn,(vn-v)/DT); unew[vid]=u
    return out,unew
# one-step (uses logged state each step, own u carried)
uprev={v:0.0 for v in ids}; sf={v:log[0][v]["sf"] for v in ids}
err={v:0.0 for v in ids}; first=None
for k in range(len(log)-1):
    tt=log[k]["t"]; apply_events(tt)
    S={v:(log[k][v]["x"],log[k][v]["v"],log[k][v]["a"]) for v in ids}
    bea={v:parse(log[k]["ccsa"][v]) for v in ids}
    ex2={v:(log[k][v]["px"],log[k][v]["py"]) for v in ids}
    out,uprev=step(S,uprev,{v:min(VMAXT,VLIM*sf[v]) for v in ids},bea,tt,ex2)
    sf={v:par[v]["ccds"]/VLIM for v in ids}
    for v in ids:
        e=max(abs(out[v][0]-log[k+1][v]["x"]),abs(out[v][1]-log[k+1][v]["v"]),abs(out[v][2]-log[k+1][v]["a"]))
        err[v]=max(err[v],e)
        if e>1e-9 and first is None: first=(k,tt,v,out[v],log[k+1][v])
print(name,"one-step max abs err:",{v:"%.2e"%err[v] for v in ids}); print("first",first)
